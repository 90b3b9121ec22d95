# A user loop (issue #15): a mass-spring-damper, m = 1, k = 2, c = 0.5, x = (position, velocity); the position is
# measured, an observer-based controller switches between a soft and a stiff tuning.
certgen: 1
name: mass-spring-damper-sampled
kind: sampled-output-feedback
dwell: {N0: 1}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [-2.0, -0.5]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [2.0]]}
    controller: {K: [[1.0, 1.0]]}
  - name: stiff
    plant: {A: [[0.0, 1.0], [-2.0, -0.5]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[4.0], [6.0]]}
    controller: {K: [[4.0, 3.0]]}
