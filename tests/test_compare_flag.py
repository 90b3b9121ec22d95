"""--no-compare (analyze) and validate's default skip only the side-by-side bounds, the simulated periodic
lower bound, the certified periodic samplers and the dwell-time brackets: the certificate's own numbers are
identical (exact float equality, same seeds, same solver path)."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.pipeline.options import FRONT_ONLY
from tests.helpers import SPECS


def test_no_compare_leaves_the_certificate_unchanged(tmp_path: Path) -> None:
    spec = SPECS / "zhang_tanwani_2019_linear.yaml"
    outs = {}
    for flag in ("--compare", "--no-compare"):
        out = tmp_path / flag.strip("-")
        res = CliRunner().invoke(app, ["analyze", str(spec), flag, "--points", "1000", "--format", "json", "-o",
                                       str(out)])
        assert res.exit_code == 0, res.output
        outs[flag] = json.loads((out / "zhang_tanwani_2019_linear.json").read_text())
    full, bare = outs["--compare"], outs["--no-compare"]
    assert len(full["bounds"]) > 1 and len(bare["bounds"]) == 1
    # linear modes keep their (cheap, monodromy) lower bound; its scan range follows the bounds compared
    assert full["tau_a_periodic_lower"] is not None
    assert bare["tau_a_periodic_lower"] is None or bare["tau_a_periodic_lower"] <= bare["tau_a_bound"]
    # the certified periodic samplers are a comparison too: only h* (cheap) is computed without them
    fp, bp = full["sampling"].pop("periodic"), bare["sampling"].pop("periodic")
    assert fp["certified"] and not bp["certified"] and fp["h_star"] == bp["h_star"]
    # the fixed-rate rule search is skipped without the comparisons, and says so
    fr, br = full["sampling"].pop("rules"), bare["sampling"].pop("rules")
    assert fr and not br
    assert "not searched" in bare["sampling"].pop("rules_note") and full["sampling"].pop("rules_note")
    # so is the event rule's standard scenario
    fc, bc = full["sampling"].pop("communication"), bare["sampling"].pop("communication")
    assert fc is not None and fc["output_mean"] > 0 and bc is None
    assert full["sampling"].pop("communication_note") == bare["sampling"].pop("communication_note") == ""
    # and the event rule's own-loop lower bound
    assert bare["sampling"].pop("event_lower") is None and bare["sampling"].pop("event_lower_note") == ""
    assert full["sampling"].pop("event_lower") is not None and full["sampling"].pop("event_lower_note")
    # so the default rule is the fixed-rate one with the comparisons, the event rule (no guaranteed minimum) without
    fd, bd = full["sampling"].pop("default_rule"), bare["sampling"].pop("default_rule")
    assert fd["source"] == "sampling.rules[0]" and fd["period"] == fr[0]["h"]
    assert all(m["output"] == m["input"] == fr[0]["h"] for m in fd["guaranteed_minimum"])
    assert bd["source"] == "sampling.event_rule" and bd["tau_a_bound"] == bare["tau_a_bound"]
    assert all(m["output"] is None and m["input"] is None for m in bd["guaranteed_minimum"])
    # and the event rule's minimum dwell time (a certificate of its own, with the comparisons)
    assert bare["sampling"].pop("mdt") is None and full["sampling"].pop("mdt")["T"] > 0
    # each run names what it left out, and the option that computes it
    assert len(bare["skipped"]) == 3 and "without --no-compare" in bare["skipped"][0]
    assert bare["skipped"][1:] == full["skipped"] and "--full" in full["skipped"][0]
    assert full["skipped"][1] == FRONT_ONLY
    for key in ("verdict", "tau_a_bound", "chi_bar", "modes", "sampling", "objective", "checks"):
        assert full[key] == bare[key], key


def test_full_cannot_go_with_no_compare() -> None:
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "zhang_tanwani_2019_linear.yaml"), "--full",
                                   "--no-compare"])
    assert res.exit_code == 2 and "--full" in res.output
