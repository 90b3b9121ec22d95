# Bad input: modes[1].controller.K has 3 columns; it must be n_u x n = 1 x 2.
certgen: 1
name: bad-k-cols
kind: sampled-output-feedback
design: {lambda: 0.5}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [1.5]]}
    controller: {K: [[1.0, 1.5]]}
  - name: stiff
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[4.0], [5.0]]}
    controller: {K: [[4.0, 3.0, 1.0]]}
