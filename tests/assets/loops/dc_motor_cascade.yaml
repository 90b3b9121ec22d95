# DC motor (speed w, current i; input voltage, output speed) under observer-based state feedback, written as
# the cascade x' = (A - BK) x + BK e, e' = (A - LC) e - L n with e = x - xhat and n the speed-sensor noise.
# Two load inertias J = 0.01 and 0.05 kg m^2 (b = 0.1, K_t = K_e = 0.01, R = 1 ohm, L = 0.5 H); K and L place
# the poles at -12, -14 and -30, -35 in each mode (scipy.signal.place_poles; rounded to 6 digits).
certgen: 1
name: dc-motor-cascade
kind: cascade
dwell: {N0: 2}
modes:
  # K = [[3.99, 7]], L = [[53], [923.98]]
  - name: light_load
    A: [[-10, 1], [-8, -16]]
    B: [[0, 0], [7.98, 14]]
    F: [[-63, 1], [-924, -2]]
    G: [[-53], [-923.98]]
  # K = [[299.99, 11]], L = [[61], [4619.98]]
  - name: heavy_load
    A: [[-2, 0.2], [-600, -24]]
    B: [[0, 0], [599.98, 22]]
    F: [[-63, 0.2], [-4620, -2]]
    G: [[-61], [-4619.98]]
