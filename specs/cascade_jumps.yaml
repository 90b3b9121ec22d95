# Two-mode linear cascade with jump maps at switches (Theorem 1 with quadratic V_p).
# x+ = J_c [x; e] (a partial reset of x that also injects the estimate error), e+ = J_o e + J_d d
# (the estimator is re-initialised with a measurement carrying the disturbance d), so the jump bound
# needs Theorem 1's rho |d|^2 term and its (1 + epsilon) split; epsilon below.
certgen: 1
name: cascade-jumps
kind: cascade
dwell: {N0: 1}
design: {epsilon: 0.1}
modes:
  - name: left
    A: [[-1.0, 0.5], [0.0, -1.5]]
    B: [[1.0], [0.0]]
    F: [[-2.0]]
    G: [[1.0]]
  - name: right
    A: [[-2.0, 0.0], [1.0, -1.0]]
    B: [[0.0], [1.0]]
    F: [[-1.0]]
    G: [[0.5]]
jumps:
  - J_c: [[0.9, 0.0, 0.1], [0.0, 1.0, 0.0]]
    J_o: [[0.5]]
    J_d: [[0.5]]
  - from: right
    to: left
    J_c: [[1.0, 0.0, 0.0], [0.2, 0.8, 0.0]]
