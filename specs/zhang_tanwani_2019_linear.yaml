# Sampled-data output feedback (Theorem 2) with two linear modes.
# Mode "paper_mode1" is mode 1 of Zhang & Tanwani (2019), Section 5, as printed:
#   A1 = [[0.5, -1], [0, 0.5]], B1 = [0; 1], C1 = [1 0], L1 = [3.5; -3], K1 = [-1.5 2.5], u = -K1 z.
#   Departure from the printed text: the observer is driven by the sampled output y_d (the paper writes
#   y; with y there is no output sampling error d_y, see ERRATA.md).
# Mode "mode2_linearised" is our second linear mode: the linearisation at the origin (x1 > 0 side) of the
# paper's mode 2 with the sign of sat(z1) in the controller corrected (u = -sat(z1) - 2 z1 - 2 z2;
# the printed +sat(z1) makes the closed loop unstable, see docs/derivations.md §6):
#   x1' = x2 + 0.25 x1, x2' = x1 + u  ->  A = [[0.25, 1], [1, 0]], K = [3 2];
#   observer gains chosen so that A - L C has the paper's error polynomial s^2 + 2 s + 2: L = [2.25; 3].
certgen: 1
name: zhang-tanwani-2019-linear
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: paper_mode1
    plant: {A: [[0.5, -1.0], [0.0, 0.5]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[3.5], [-3.0]]}
    controller: {K: [[-1.5, 2.5]]}
  - name: mode2_linearised
    plant: {A: [[0.25, 1.0], [1.0, 0.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[2.25], [3.0]]}
    controller: {K: [[3.0, 2.0]]}
