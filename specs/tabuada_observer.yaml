# Sampled-data output feedback on Tabuada's plant (IEEE TAC 52(9), 2007, the event-triggered benchmark):
# x' = A x + B u with A = [[0, 1], [-2, 3]] (unstable), B = [0; 1], and only the position measured (C = [1 0]),
# so the controller runs an observer. u = -K z with K = [-1 4], which gives A - B K = [[0, 1], [-1, -1]]
# (the closed loop of Tabuada's state-feedback example). Observer poles -4 and -5: L = [12; 54]
# (det(sI - (A - L C)) = s^2 + 9 s + 20). One mode, so no switching: the ADT bound is 0 and the certificate is
# about the event rule and its periodic baseline (h* = 0.1387 s with the observer, against 0.5949 s for
# Tabuada's state feedback: the observer is what makes slow periodic sampling fail).
certgen: 1
name: tabuada-observer
kind: sampled-output-feedback
dwell: {N0: 1}
design: {lambda: 0.5}
modes:
  - name: tabuada
    plant: {A: [[0.0, 1.0], [-2.0, 3.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}
    observer: {L: [[12.0], [54.0]]}
    controller: {K: [[-1.0, 4.0]]}
