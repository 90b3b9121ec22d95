# A scalar sampled loop with two modes, small enough that a time-regularised certificate (16 matrices of
# size 4 per mode) solves in well under a second per SDP: tests/test_time_regularised.py.
certgen: 1
name: scalar-two-mode
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: unstable
    plant: {A: [[1.0]], B: [[1.0]], C: [[1.0]]}
    observer: {L: [[4.0]]}
    controller: {K: [[3.0]]}
  - name: stable
    plant: {A: [[-0.5]], B: [[1.0]], C: [[2.0]]}
    observer: {L: [[1.0]]}
    controller: {K: [[1.0]]}
