# Three-mode linear cascade with a proposed ADT (Section 3, Corollary 1): is tau_a = 40 certified?
# A scalar estimation error e (n_o = 1) drives a two-state plant whose closed loop changes with the
# operating point (three gain-scheduled modes; numbers are ours, chosen to be Hurwitz but different).
certgen: 1
name: cascade-three-mode
kind: cascade
dwell: {tau_a: 40.0, N0: 1}
modes:
  - name: low
    A: [[-1.0, 1.0], [0.0, -2.0]]
    B: [[0.0], [1.0]]
    F: [[-1.0]]
    G: [[1.0]]
  - name: mid
    A: [[-0.5, 2.0], [-1.0, -1.0]]
    B: [[1.0], [0.0]]
    F: [[-2.0]]
    G: [[0.5]]
  - name: high
    A: [[-3.0, 0.0], [1.0, -0.7]]
    B: [[0.5], [0.5]]
    F: [[-1.5]]
    G: [[1.0]]
