"""End-to-end: every shipped spec analyses to a verdict, and the CLI maps it to the exit code."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.pipeline import Options, analyze
from tests.helpers import SPECS


@pytest.mark.parametrize("spec", sorted(SPECS.glob("cascade_*.yaml")), ids=lambda p: p.stem)
def test_shipped_cascade_specs_are_certified(spec):
    cert = analyze(spec, Options(points=2000))
    assert cert.verdict == "certified", cert.reasons
    assert cert.tau_a_bound is not None and cert.tau_a_bound >= 0
    assert all(c.status != "failed" for c in cert.checks)


def test_cli_analyze_writes_json(tmp_path):
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "cascade_two_mode.yaml"), "-o", str(tmp_path),
                                   "--format", "json", "--points", "1000"])
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "cascade_two_mode.json").read_text())
    assert data["verdict"] == "certified"
    assert data["tau_a_bound"] > 0
