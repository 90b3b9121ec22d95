# Sampled-data output feedback with a cubic spring: not globally Lipschitz, so certgen certifies it only
# on a declared region (issue 5; docs/derivations.md §9). The certificate is REGIONAL: it names a set of
# initial states of the whole hybrid state (x, the estimation error e = z - x, the filter states
# eta_o, eta_c) and proves that the closed loop stays in the box below, sampling errors included:
# on the flow set |d_y| <= mu_o sqrt(eta_o) and |d_z| <= mu_c sqrt(eta_c), and the eta's are bounded by the
# invariant level.
# Mode "cubic": x2' = -x1 + 0.2 x1^3 + u; the observer injects the measured nonlinearity 0.2 y^3, so that
# the error dynamics at d_y = 0 do not depend on x (assumption L4). Mode "linear": a matrix mode.
# Numbers ours.
certgen: 1
name: sampled-regional
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
region:
  box:
    x1: [-1, 1]
    x2: [-1, 1]
    e1: [-0.5, 0.5]
    e2: [-0.5, 0.5]
    dy1: [-0.2, 0.2]
    dz1: [-0.2, 0.2]
    dz2: [-0.2, 0.2]
modes:
  - name: cubic
    plant:
      f: ["x2", "-x1 + 0.2*x1**3 + u1"]
      h: ["x1"]
    observer:
      f: ["z2 + 3*(y1 - z1)", "-z1 + 0.2*y1**3 + u1 + 2*(y1 - z1)"]
    controller:
      k: ["-z1 - 2*z2"]
  - name: linear
    plant: {A: [[0.0, 1.0], [-1.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[3.0], [2.0]]}
    controller: {K: [[1.0, 2.0]]}
