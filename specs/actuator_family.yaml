# A family: a mass driven by an actuator whose gain b is known only to +-15 %, with a viscous friction c
# between 0 and 0.4, switched between two state-feedback controllers u = -K_p x, x = (position, velocity): a
# stiff one, K = [9, 0.6], and a soft one, K = [1, 0.6]. Both closed loops are lightly damped oscillators of
# different frequencies, the classic pair that fast switching destabilises, so the family has a real ADT
# threshold. Every entry is affine in b and c: the box's four vertices cover it exactly (docs/derivations.md §11,
# docs/families.md). One V_p for the whole box (parameters that may vary in time) costs a factor 3 here; the
# certificate's constant-parameter claim, with V_p depending on b and c, is within 1.04 of the worst single value.
# At +-30 % no common V_p exists (a gain varying in time can pump energy into the stiff oscillator), and only the
# constant-parameter claim is left.
certgen: 1
name: actuator-family
kind: cascade
description: controller switching under actuator-gain and friction uncertainty
units: {time: s}
parameters:
  b: {value: 1.0, range: [0.85, 1.15]}
  c: {value: 0.2, range: [0.0, 0.4]}
dwell: {N0: 1}
modes:
  - name: stiff
    A: [[0.0, 1.0], ["-9*b", "-c - 0.6*b"]]
  - name: soft
    A: [[0.0, 1.0], ["-b", "-c - 0.6*b"]]
