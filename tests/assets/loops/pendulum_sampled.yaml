# A user loop (issue #15): an inverted pendulum linearised at the top, theta'' = (g / l) theta + u, l = 1 m; the
# angle is measured, an observer-based controller switches between two tunings.
certgen: 1
name: pendulum-sampled
kind: sampled-output-feedback
dwell: {N0: 1}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [9.81, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[8.0], [30.0]]}
    controller: {K: [[20.0, 6.0]]}
  - name: stiff
    plant: {A: [[0.0, 1.0], [9.81, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[12.0], [60.0]]}
    controller: {K: [[30.0, 10.0]]}
