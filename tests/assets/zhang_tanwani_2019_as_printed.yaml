# Literal transcription of Zhang & Tanwani (2019), Section 5, as printed: mode 2's controller is
# u = sat(z1) + K2 z with K2 = [-2 -2] and L2 = [2; 2]. (The observer's y is the sampled output y_d by
# the spec convention.) certgen must reject this spec by itself: see tests/test_paper_example.py.
certgen: 1
name: zhang-tanwani-2019-as-printed
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: mode1
    plant: {A: [[0.5, -1.0], [0.0, 0.5]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[3.5], [-3.0]]}
    controller: {K: [[-1.5, 2.5]]}
  - name: mode2
    plant:
      f: ["x2 + 0.25*abs(x1)", "sat(x1) + u1"]
      h: ["x1"]
    observer:
      f: ["z2 + 0.25*abs(y1) + 2*(y1 - z1)", "sat(y1) + u1 + 2*(y1 - z1)"]
    controller:
      k: ["sat(z1) + (-2)*z1 + (-2)*z2"]
