# Not certifiable: in mode 'wrong_observer' A - L C = [[0.5, 1], [0, 0]] has eigenvalues 0.5 and 0.
certgen: 1
name: nonhurwitz-observer
kind: sampled-output-feedback
design: {lambda: 0.5}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [1.5]]}
    controller: {K: [[1.0, 1.5]]}
  - name: wrong_observer
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[-0.5], [0.0]]}
    controller: {K: [[4.0, 3.0]]}
