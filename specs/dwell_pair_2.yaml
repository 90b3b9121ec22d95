# Published dwell-time benchmark pair 2 (Geromel & Colaneri, SIAM J. Control Optim. 45(5), 2006; MDT bound 0.6222 as
# tabulated by Briat, Syst. Control Lett. 78, 2015, Table 1), written as a plain switched linear system:
# the modes give A alone (certgen adds a decoupled error stage internally), so the certificate is about
# x' = A_sigma x. N0 = 1: an ADT signal with N0 = 1 is a minimum dwell-time signal, so the certificate's dwell
# bracket (certified MDT, unstable signal found) is the answer to "how far from the truth"; docs/dwell_time.md
# has the measured brackets.
certgen: 1
name: dwell-pair-2
kind: cascade
dwell: {N0: 1}
modes:
  - name: A1
    A: [[0.0, 1.0], [-2.0, -1.0]]
  - name: A2
    A: [[0.0, 1.0], [-9.0, -1.0]]
