# Two-mode linear cascade (Section 3, Corollary 1).
# Mode "observer_feedback" is mode 1 of the paper's Section 5 written as a cascade without sampling:
# with e = z - x and d the output measurement noise, x' = (A - BK) x - BK e and e' = (A - LC) e + L d,
# for A = [[0.5, -1], [0, 0.5]], B = [0; 1], C = [1 0], L = [3.5; -3], K = [-1.5 2.5].
# Mode "damped" is a lightly damped oscillator driven by a first-order estimation error (our choice).
certgen: 1
name: cascade-two-mode
kind: cascade
dwell: {N0: 2}
modes:
  - name: observer_feedback
    A: [[0.5, -1.0], [1.5, -2.0]]
    B: [[0.0, 0.0], [1.5, -2.5]]
    F: [[-3.0, -1.0], [3.0, 0.5]]
    G: [[3.5], [-3.0]]
  - name: damped
    A: [[0.0, 1.0], [-2.0, -0.8]]
    B: [[0.0, 0.0], [1.0, 0.5]]
    F: [[-2.0, 0.0], [1.0, -1.5]]
    G: [[1.0], [0.5]]
