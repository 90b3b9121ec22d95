# A family: the paper's example (Zhang & Tanwani 2019, Section 5; the two linear modes of
# zhang_tanwani_2019_linear.yaml) with an uncertain plant input gain b: B = [0; b] in both modes, b within
# +-20 % of the printed 1. The observer copies the plant, b included (an observer scheduled on, or calibrated
# to, the unit's gain); L and K are the printed gains, fixed. Every entry is affine in b, so the two vertices
# b = 0.8 and b = 1.2 cover the box exactly: `certgen analyze` certifies one V_p per mode and one event rule for
# every b in the box, also varying in time (docs/families.md).
certgen: 1
name: zhang-tanwani-2019-family
kind: sampled-output-feedback
description: the paper's two linear modes with an uncertain input gain b
parameters:
  b: {value: 1.0, range: [0.8, 1.2]}
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: paper_mode1
    plant: {A: [[0.5, -1.0], [0.0, 0.5]], B: [[0.0], ["b"]], C: [[1.0, 0.0]]}
    observer: {L: [[3.5], [-3.0]]}
    controller: {K: [[-1.5, 2.5]]}
  - name: mode2_linearised
    plant: {A: [[0.25, 1.0], [1.0, 0.0]], B: [[0.0], ["b"]], C: [[1.0, 0.0]]}
    observer: {L: [[2.25], [3.0]]}
    controller: {K: [[3.0, 2.0]]}
