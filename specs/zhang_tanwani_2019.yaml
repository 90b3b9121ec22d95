# The example of Zhang & Tanwani (2019), Section 5: two modes, sampled-data output feedback (Theorem 2).
# certgen designs the filters and thresholds itself (D1-D3, derived in docs/derivations.md §5), so the
# printed formulas for rho, mu, nu_bar and the bound tau_a > ln(chi_bar)/eps are not transcribed; their
# errata are tabulated in docs/derivations.md §6.
#
# Departures from the printed text, each with its reason:
# 1. Mode 2's controller is u = -sat(z1) + K2 z with K2 = [-2 -2]. The paper prints +sat(z1); with it the
#    unsampled closed loop is x1' = x2 + 0.25|x1|, x2' = 2 sat(x1) - 2 x1 - 2 x2, which has a second
#    equilibrium at (4/3, -1/3) and, for 0 < x1 < 1, the eigenvalue +0.25. certgen finds this on the
#    literal transcription (tests/assets/zhang_tanwani_2019_as_printed.yaml) and refuses to certify it.
# 2. Both observers are driven by the sampled output y_d (in the spec language `y1` in an observer means
#    y_d); the paper writes y, which leaves no output sampling error d_y (ERRATA.md).
# Mode 1 is linear and given by matrices (u = -K1 z with K1 = [-1.5 2.5]); mode 2 by expressions.
certgen: 1
name: zhang-tanwani-2019
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: mode1
    plant: {A: [[0.5, -1.0], [0.0, 0.5]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[3.5], [-3.0]]}
    controller: {K: [[-1.5, 2.5]]}
  - name: mode2
    plant:
      f: ["x2 + 0.25*abs(x1)", "sat(x1) + u1"]
      h: ["x1"]
    observer:
      f: ["z2 + 0.25*abs(y1) + 2*(y1 - z1)", "sat(y1) + u1 + 2*(y1 - z1)"]
    controller:
      k: ["-sat(z1) - 2*z1 - 2*z2"]
