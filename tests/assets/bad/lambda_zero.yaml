certgen: 1
name: bad-sampled
kind: sampled-output-feedback
design: {lambda: 0}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [1.5]]}
    controller: {K: [[1.0, 1.5]]}
