# A family: a mass on a spring and a damper, switching between a soft and a stiff spring (a second spring
# engages). The stiffness k and the damping c vary over the declared ranges; the mass is fixed. The matrices
# are written in the parameters, and their entries are affine in k and c, so the box's four vertices cover it
# exactly: `certgen analyze` certifies the whole box (ROBUST, one V_p per mode for every k and c in it, even
# varying in time), `certgen sweep` maps the certificate of each value (docs/families.md).
certgen: 1
name: msd-family
kind: cascade
description: mass-spring-damper, soft and stiff spring, x = (position, velocity)
units: {time: s}
parameters:
  m: {value: 1.0, unit: kg}
  k: {value: 2.0, range: [1.5, 3.0], unit: N/m}
  c: {value: 2.0, range: [1.5, 2.5], unit: N s/m}
dwell: {N0: 1}
modes:
  - name: soft
    A: [[0.0, 1.0], ["-k/m", "-c/m"]]
  - name: stiff
    A: [[0.0, 1.0], ["-4*k/m", "-c/m"]]
