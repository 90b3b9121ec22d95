# Sampled-data output feedback (Theorem 2): a double integrator (position measured) switched between a
# soft and a stiff observer-based controller, e.g. a positioning stage that changes its tuning with the
# payload. Linear modes; all numbers ours. x1 = position, x2 = velocity.
#   soft:  K = [1 1.5]  (closed-loop poles -0.75 +- 0.66i), L = [2; 1.5]
#   stiff: K = [4 3]    (poles -1, -2... of s^2 + 3 s + 4), L = [4; 5]
certgen: 1
name: sampled-double-integrator
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [1.5]]}
    controller: {K: [[1.0, 1.5]]}
  - name: stiff
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[4.0], [5.0]]}
    controller: {K: [[4.0, 3.0]]}
