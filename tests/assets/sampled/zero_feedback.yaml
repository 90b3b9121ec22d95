# Degenerate but stable: K = 0 on a Hurwitz plant, so gamma_c = gamma_c_d = 0 (no input channel to sample).
certgen: 1
name: zero-feedback
kind: sampled-output-feedback
design: {lambda: 0.5}
modes:
  - name: open_loop_stable
    plant: {A: [[-1.0, 1.0], [0.0, -2.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[1.0], [0.5]]}
    controller: {K: [[0.0, 0.0]]}
