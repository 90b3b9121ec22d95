# Not certifiable: in mode 'wrong_controller' A - B K = [[0, 1], [0.5, 0]] has eigenvalues +-0.7071.
certgen: 1
name: nonhurwitz-controller
kind: sampled-output-feedback
design: {lambda: 0.5}
modes:
  - name: soft
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.0], [1.5]]}
    controller: {K: [[1.0, 1.5]]}
  - name: wrong_controller
    plant: {A: [[0.0, 1.0], [0.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[4.0], [5.0]]}
    controller: {K: [[-0.5, 0.0]]}
