# Inverted pendulum linearised about the upright (angle, rate; input torque / (m l^2), output angle) under
# observer-based state feedback, as the cascade x' = (A - BK) x + BK e, e' = (A - LC) e - L n (n: angle-sensor
# noise). Two arm lengths, g / l = 9.81 and 19.62 1/s^2, damping 0.1 and 0.4; K and L place the poles at -2, -3
# and -8, -10 in each mode (scipy.signal.place_poles; rounded to 6 digits).
certgen: 1
name: pendulum-cascade
kind: cascade
dwell: {N0: 2}
modes:
  # K = [[15.81, 4.9]], L = [[17.9], [88.02]]
  - name: long_arm
    A: [[0, 1], [-6, -5]]
    B: [[0, 0], [15.81, 4.9]]
    F: [[-17.9, 1], [-78.21, -0.1]]
    G: [[-17.9], [-88.02]]
  # K = [[25.62, 4.6]], L = [[17.6], [92.58]]
  - name: short_arm
    A: [[0, 1], [-6, -5]]
    B: [[0, 0], [25.62, 4.6]]
    F: [[-17.6, 1], [-72.96, -0.4]]
    G: [[-17.6], [-92.58]]
