# Two-mode nonlinear cascade (Theorem 1 / Corollary 1 through polytopic enclosures; docs/derivations.md §8).
# Mode "tanh_spring": a damped oscillator with a saturating (tanh) spring, driven by a first-order
# estimation error whose own dynamics have a saturated correction term.
# Mode "sin_coupling": a plant with a sin coupling between its states; the error is driven by |d|.
# Every term is globally Lipschitz and vanishes at the origin, as (L1)-(L2) and f(0, 0) = 0 require;
# certgen encloses each Jacobian by interval arithmetic over the whole space (numbers ours).
certgen: 1
name: cascade-nonlinear
kind: cascade
dwell: {N0: 1}
modes:
  - name: tanh_spring
    f_c: ["x2", "-x1 - x2 - 0.5*tanh(x1) + e1"]
    f_o: ["-2*e1 + 0.5*sat(e1) + d1"]
  - name: sin_coupling
    f_c: ["-x1 + 0.5*sin(x2)", "-2*x2 + e1"]
    f_o: ["-e1 + 0.5*abs(d1)"]
