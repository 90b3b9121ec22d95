"""Regressions from the soundness review: each would have let a certificate overclaim."""

from __future__ import annotations

from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.pipeline import Options, analyze

OFFSET = """certgen: 1
name: offset
kind: sampled-output-feedback
modes:
  - name: m
    plant: {{f: ["x2", "-x1 + u1"], h: ["{h}"]}}
    observer: {{f: ["z2 + 2*(y1 - z1)", "-z1 + u1 + 2*(y1 - z1)"]}}
    controller: {{k: ["{k}"]}}
"""


def test_a_constant_offset_is_not_certified(write_spec):
    # a 1e-5 offset moves the equilibrium to (5e-6, 0) but leaves every Jacobian box unchanged
    for h, k in (("x1", "-z1 - 2*z2 + 0.00001"), ("x1 + 0.5", "-z1 - 2*z2")):
        res = CliRunner().invoke(app, ["analyze", str(write_spec(OFFSET.format(h=h, k=k))), "--points", "500"])
        assert res.exit_code == 2, res.output
        assert "origin is not an equilibrium" in res.output and "modes[0]" in res.output


def test_single_sampled_mode_has_bound_zero_exactly(write_spec):
    cert = analyze(write_spec(OFFSET.format(h="x1", k="-z1 - 2*z2")), Options(points=500, compare=False))
    assert cert.verdict == "certified", cert.reasons
    assert cert.tau_a_bound == 0.0


NL_CASCADE = """certgen: 1
name: nlc
kind: cascade
modes:
  - name: a
    f_c: ["-x1 + 0.5*sat(x2)", "-x2 + e1"]
    f_o: ["-e1 + 0.5*tanh(d1)"]
  - name: b
    f_c: ["-x1 + 2*x2", "0.3*sat(x1) - x2 + e1"]
    f_o: ["-2*e1 + d1"]
"""


def test_nonlinear_cascade_bound_is_never_labelled_proved(write_spec):
    cert = analyze(write_spec(NL_CASCADE), Options(points=500, compare=False))
    assert cert.verdict == "certified", cert.reasons
    assert all(b.status != "proved" for b in cert.bounds)
    decrease = [c for c in cert.checks if c.method == "exact" and c.name.startswith("V_p'")]
    assert decrease and all(c.status == "passed" for c in decrease)


def test_interval_failures_are_spec_errors(write_spec):
    for f in ("sqrt(x1)**3", "sqrt(-abs(x1) - 1)", "exp(sat(x1)*800)"):
        text = NL_CASCADE.replace('"-x1 + 0.5*sat(x2)"', f'"-x1 + 0.1*{f}"')
        res = CliRunner().invoke(app, ["analyze", str(write_spec(text)), "--points", "500"])
        assert res.exit_code == 2, (f, res.output)
        assert "internal error" not in res.output and "modes[0].f_c[0]" in res.output
