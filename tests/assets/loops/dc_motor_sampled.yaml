# A user loop (issue #15): a DC motor, x = (speed, current), J = 0.01, b = 0.1, K_t = K_e = 0.01, R = 1, L = 0.5;
# the speed is measured, an observer-based controller switches between a gentle and a fast tuning.
certgen: 1
name: dc-motor-sampled
kind: sampled-output-feedback
dwell: {N0: 1}
modes:
  - name: gentle
    plant: {A: [[-10.0, 1.0], [-0.02, -2.0]], B: [[0.0], [2.0]], C: [[1.0, 0.0]]}
    observer: {L: [[5.0], [1.0]]}
    controller: {K: [[0.5, 0.2]]}
  - name: fast
    plant: {A: [[-10.0, 1.0], [-0.02, -2.0]], B: [[0.0], [2.0]], C: [[1.0, 0.0]]}
    observer: {L: [[10.0], [5.0]]}
    controller: {K: [[2.0, 1.0]]}
