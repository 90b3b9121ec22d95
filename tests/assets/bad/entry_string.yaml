certgen: 1
name: bad-example
kind: cascade
modes:
  - name: a
    A: [[-1.0, 0.0], [0.0, -2.0]]
    B: [[1.0], [0.0]]
    F: [[-1.0]]
    G: [[1.0]]
  - name: b
    A: [[-2.0, 'one'], [0.0, -1.0]]
    B: [[0.0], [1.0]]
    F: [[-3.0]]
    G: [[0.5]]
