# Two-mode cascade with cubic terms: not globally Lipschitz, so certgen certifies it only on a declared
# region (issue 5; docs/derivations.md §9). The certificate is REGIONAL: it names a set of initial states
# (a sublevel set of V that allows for the growth chi^N0 at switches) and proves that solutions from it
# stay in the box below, where the Jacobian enclosures, the LMIs and every constant hold.
# Mode "softening": a damped oscillator whose spring softens, x2' = -x1 + 0.3 x1^3 - x2 + e1: on |x1| <= 1
# the spring slope -1 + 0.9 x1^2 stays negative; far outside, the origin is not even the only equilibrium
# (x1 = +-1.826 are equilibria), so no global certificate exists.
# Mode "hardening": x1' = -x1 - x1^3 + x2 (globally stable, but not globally Lipschitz), and the error
# dynamics have a cubic term, e1' = -2 e1 + 0.5 e1^3 + d1 (unstable for |e1| > 2).
# Numbers ours.
certgen: 1
name: cascade-regional
kind: cascade
dwell: {N0: 1}
region:
  box:
    x1: [-1, 1]
    x2: [-1, 1]
    e1: [-0.5, 0.5]
  disturbance: 0.0002    # sup_t |d(t)|: the claim holds for every disturbance up to this amplitude
modes:
  - name: softening
    f_c: ["x2", "-x1 + 0.3*x1**3 - x2 + e1"]
    f_o: ["-2*e1 + 0.5*e1**3 + d1"]
  - name: hardening
    f_c: ["-x1 - x1**3 + x2", "-2*x2 + e1"]
    f_o: ["-e1 + 0.5*abs(d1)"]
