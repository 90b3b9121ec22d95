# Mass-spring-damper (position, velocity; input force, output position; m = 1, c = 0.2, k = 1 or 4) under
# observer-based state feedback, as the cascade x' = (A - BK) x + BK e, e' = (A - LC) e - L n (n: position-
# sensor noise). K and L place the poles at -1, -1.5 and -5, -6 in each mode (scipy.signal.place_poles).
certgen: 1
name: mass-spring-damper-cascade
kind: cascade
dwell: {N0: 2}
modes:
  # K = [[0.5, 2.3]], L = [[10.8], [26.84]]
  - name: soft_spring
    A: [[0, 1], [-1.5, -2.5]]
    B: [[0, 0], [0.5, 2.3]]
    F: [[-10.8, 1], [-27.84, -0.2]]
    G: [[-10.8], [-26.84]]
  # K = [[-2.5, 2.3]], L = [[10.8], [23.84]]
  - name: stiff_spring
    A: [[0, 1], [-1.5, -2.5]]
    B: [[0, 0], [-2.5, 2.3]]
    F: [[-10.8, 1], [-27.84, -0.2]]
    G: [[-10.8], [-23.84]]
