# Bad input: modes[0].observer.L has 3 rows; the state has n = 2 (L must be n x n_y = 2 x 1).
certgen: 1
name: bad-l-rows
kind: sampled-output-feedback
design: {lambda: 0.5}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [1.5], [0.5]]}
    controller: {K: [[1.0, 1.5]]}
