"""Flags on practically empty claims, and the spec's time unit (issue #17; certgen.pipeline.flags).

The flagged case is the DC motor loop of tests/assets/loops under the max-decay design, which certifies
tau_a > 6.9e3 while its slowest mode settles with time constant 1/12: the flag's numbers are recomputed here
from the spec's matrices (numpy eigenvalues), not taken from certgen.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.numeric import fmt_up
from certgen.pipeline import Options, analyze
from tests.helpers import ASSETS, SPECS

DC = ASSETS / "loops" / "dc_motor_cascade.yaml"


def _tau_slow(path: Path) -> float:
    raw = YAML(typ="safe").load(path.read_text())
    rates = [-max(np.linalg.eigvals(np.array(m[k], dtype=float)).real) for m in raw["modes"] for k in ("A", "F")]
    return 1.0 / min(rates)


def test_a_bound_of_a_thousand_settling_times_is_flagged() -> None:
    cert = analyze(DC, Options(points=500, compare=False, objective="max-decay"))
    tau = _tau_slow(DC)
    assert cert.verdict == "certified" and cert.tau_a_bound is not None and cert.a is not None
    assert cert.tau_a_bound > 1e3 * tau  # the premise: this certificate is practically empty
    from certgen.numeric import fmt_up

    # the bound printed rounded up (a threshold), never below the proved one
    assert any(f.startswith(f"the bound tau_a > {fmt_up(cert.tau_a_bound)}") and f"{cert.tau_a_bound / tau:.3g} x" in f
               for f in cert.flags), cert.flags
    assert float(fmt_up(cert.tau_a_bound)) >= cert.tau_a_bound
    assert (cert.a * tau < 1e-3) == any("decay rate" in f for f in cert.flags)
    # the capped default of the same loop is not flagged
    default = analyze(DC, Options(points=500, compare=False))
    assert default.tau_a_bound is not None and default.tau_a_bound <= 1e3 * tau and default.flags == []


def test_units_are_printed_beside_the_bound_and_in_the_guarantee(tmp_path: Path) -> None:
    text = (SPECS / "cascade_two_mode.yaml").read_text().replace("kind: cascade\n", "kind: cascade\nunits: {time: s}\n")
    spec = tmp_path / "with_units.yaml"
    spec.write_text(text)
    cert = analyze(spec, Options(points=500, compare=False))
    assert cert.time_unit == "s" and "(time in s;" in cert.guarantee
    res = CliRunner().invoke(app, ["analyze", str(spec), "--no-compare", "--points", "500"])
    assert res.exit_code == 0, res.output
    assert cert.tau_a_bound is not None
    assert f"tau_a > {fmt_up(cert.tau_a_bound, 6)} s" in res.output  # a certified bound is printed rounded up
    bad = tmp_path / "bad_units.yaml"
    bad.write_text(text.replace("units: {time: s}", "units: {time: 'seconds!'}"))
    res = CliRunner().invoke(app, ["analyze", str(bad), "--no-compare"])
    assert res.exit_code == 2 and "units" in res.output
