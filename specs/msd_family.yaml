# A family: a mass on a spring and a damper, switching between a soft and a stiff spring (a second spring
# engages). The mass, stiffness and damping are named parameters; the matrices are written in them.
# `certgen analyze` certifies the values below; `certgen sweep` maps the declared ranges (each point's
# certificate holds at its own values only: a certificate over the whole box is not claimed).
certgen: 1
name: msd-family
kind: cascade
description: mass-spring-damper, soft and stiff spring, x = (position, velocity)
units: {time: s}
parameters:
  m: {value: 1.0, range: [0.5, 2.0], unit: kg}
  k: {value: 2.0, range: [1.0, 4.0], unit: N/m}
  c: {value: 0.6, range: [0.2, 1.2], unit: N s/m}
dwell: {N0: 1}
modes:
  - name: soft
    A: [[0.0, 1.0], ["-k/m", "-c/m"]]
  - name: stiff
    A: [[0.0, 1.0], ["-9*k/m", "-c/m"]]
