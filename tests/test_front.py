"""``analyze --front`` (certgen.pipeline.front): one certificate per bound factor against what its event rule sends.

The front of the linearised paper example at F = 2 and F = 3 (the default factor, so that point is the analysis's own
design): each point's bound stays within F x the smallest bound, the point at the default factor is the
certificate's, and a larger factor buys larger thresholds and fewer events (strictly: theta doubles between these
two factors on this loop). The reports carry the table and the figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from certgen.certificate import Certificate
from certgen.cli.app import app
from certgen.numeric import fmt_up
from certgen.pipeline.api import Analysis, run_analysis
from certgen.pipeline.front import event_front, with_front
from certgen.pipeline.options import FRONT_ONLY, Options
from certgen.report import write_reports
from certgen.spec.load import load_spec
from tests.helpers import SPECS

LINEAR = SPECS / "zhang_tanwani_2019_linear.yaml"


@pytest.fixture(scope="module")
def fronted() -> tuple[Analysis, Analysis]:
    """(the analysis without the comparisons, the same with its front at F = 2 and 3)."""
    a = run_analysis(load_spec(LINEAR), Options(points=2000, compare=False))
    return a, with_front(a, (2.0, 3.0))


def test_each_point_is_within_its_factor_and_the_default_point_is_the_certificate(fronted):
    a, fa = fronted
    s = a.certificate.sampling
    assert s is not None and s.thresholds is not None and s.thresholds.factor == 3.0
    front = fa.certificate.sampling.front  # type: ignore[union-attr]
    assert front is not None and [p.factor for p in front.points] == [2.0, 3.0]
    smallest = s.thresholds.smallest_bound
    assert smallest is not None and smallest > 0
    for p in front.points:
        assert p.verdict == "certified", p.note
        assert p.tau_a_bound is not None and p.tau_a_bound <= p.factor * smallest * (1 + 1e-9)
    two, three = front.points
    assert three.tau_a_bound == a.certificate.tau_a_bound and three.theta == s.thresholds.theta
    assert two.tau_a_bound < three.tau_a_bound and two.theta is not None and two.theta < three.theta
    assert front.h_star == s.periodic.h_star  # type: ignore[union-attr]


def test_the_reused_point_is_what_the_front_would_compute_at_that_factor(fronted):
    """The point at the certificate's own factor is the certificate; computed afresh through the front's own path
    (the validated spec dumped, the factor written into design, no comparisons) it must be the same design."""
    from certgen.pipeline.front import _point

    a, fa = fronted
    doc = a.loaded.spec.model_dump(mode="json", by_alias=True, exclude_unset=True)
    fresh = _point((doc, a.certificate.spec.name, 3.0))
    three = fa.certificate.sampling.front.points[1]  # type: ignore[union-attr]
    assert fresh.verdict == "certified", fresh.note
    assert (fresh.tau_a_bound, fresh.theta, fresh.rate) == (three.tau_a_bound, three.theta, three.rate)
    assert fresh.communication == three.communication


def test_a_larger_factor_sends_less_on_both_channels(fronted):
    _, fa = fronted
    two, three = fa.certificate.sampling.front.points  # type: ignore[union-attr]
    c2, c3 = two.communication, three.communication
    assert c2 is not None and c3 is not None and c2.converged and c3.converged
    assert c2.output_mean is not None and c3.output_mean is not None and c3.output_mean > c2.output_mean
    assert c2.input_mean is not None and c3.input_mean is not None and c3.input_mean > c2.input_mean


def test_the_front_is_only_in_the_certificate_that_asked_for_it(fronted):
    a, fa = fronted
    assert FRONT_ONLY in a.certificate.skipped and FRONT_ONLY not in fa.certificate.skipped
    assert a.certificate.sampling.front is None  # type: ignore[union-attr]
    # the rest of the certificate is the analysis's own, and the JSON round-trips through the schema
    d, f = json.loads(a.certificate.to_json()), json.loads(fa.certificate.to_json())
    front = f["sampling"].pop("front")
    assert d["sampling"].pop("front") is None and front["points"]
    assert {k: v for k, v in d.items() if k != "skipped"} == {k: v for k, v in f.items() if k != "skipped"}
    assert Certificate.model_validate_json(fa.certificate.to_json()).to_json() == fa.certificate.to_json()


def _md_rows(md: str) -> list[list[str]]:
    section = md[md.index("### The event rule's front"):]
    table = section[:section.index("\n\n", section.index("| F |"))]
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in r.strip("| ").split(" | ")] for r in rows[2:]]


def test_reports_show_the_table_and_the_figure(fronted, tmp_path: Path):
    _, fa = fronted
    cert = fa.certificate
    files = write_reports(cert, tmp_path, ["json", "md", "tex"], None, fa.model, fa.loaded.spec)
    names = {p.name for p in files}
    assert {"zhang_tanwani_2019_linear_front.svg", "zhang_tanwani_2019_linear_front.pdf"} <= names
    md = (tmp_path / "zhang_tanwani_2019_linear.md").read_text(encoding="utf-8")
    assert "](zhang_tanwani_2019_linear_front.svg)" in md
    front = cert.sampling.front  # type: ignore[union-attr]
    assert front is not None and front.h_star is not None
    rows = _md_rows(md)
    assert len(rows) == len(front.points)
    for row, p in zip(rows, front.points, strict=True):
        c = p.communication
        assert c is not None and c.output_mean is not None and c.input_mean is not None
        assert row[0] == f"{p.factor:g}"
        # the bound is shown rounded up, never below the certificate's
        assert row[1] == fmt_up(p.tau_a_bound)
        assert row[4] == f"{c.output_mean / front.h_star:.3g} / {c.input_mean / front.h_star:.3g}"
    # without the comparisons there is no certified periodic sampler or fixed-rate rule to put beside it, and the
    # report says so rather than leaving the reader to wonder
    assert "No sampler with a guaranteed minimum inter-event time is in this certificate" in md
    svg = (tmp_path / "zhang_tanwani_2019_linear_front.svg").read_text(encoding="utf-8")
    assert "periodic sampling limit" in svg
    tex = (tmp_path / "zhang_tanwani_2019_linear.tex").read_text(encoding="utf-8")
    assert "zhang_tanwani_2019_linear_front" in tex.replace("\\_", "_")


def test_event_front_refuses_bad_factors_and_says_why_a_design_has_no_front(fronted):
    a, _ = fronted
    for bad in (0.5, 2e3, float("nan")):
        with pytest.raises(ValueError, match=r"in \[1, 1000\]"):
            event_front(a, (bad,))
    d13 = run_analysis(load_spec(LINEAR), Options(points=500, compare=False, objective="max-decay"))
    front = event_front(d13, (2.0,))
    assert front.points == [] and "min-bound" in front.note


def test_cli_front_needs_a_sampled_spec_and_says_so_before_analysing(tmp_path: Path):
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "cascade_two_mode.yaml"), "--front"])
    assert res.exit_code == 2 and "bad option: --front" in res.output and "cascade_two_mode.yaml" in res.output


def test_cli_option_errors_name_the_option_at_fault_before_any_analysis():
    spec = str(SPECS / "cascade_two_mode.yaml")
    for args, want, not_want in ((["--objective", "maxdecay"], "--objective takes", "--format"),
                                 (["--format", "pdf"], "--format takes", "--objective"),
                                 (["--simulate"], "--simulate needs -o", "certified")):
        res = CliRunner().invoke(app, ["analyze", spec, *args])
        assert res.exit_code == 2 and want in res.output and not_want not in res.output, (args, res.output)


def test_a_sampled_spec_without_a_design_keeps_its_verdict_and_reasons_with_front():
    """A sampled loop whose controller is not stabilising has no sampling section to trade: exit 1 with the
    reasons, not a usage error."""
    from certgen.pipeline.run import run_spec

    res = run_spec(Path(__file__).parent / "assets" / "sampled" / "nonhurwitz_controller.yaml", None, 500, None,
                   compare=False, front=True)
    assert res.code == 1 and res.cert is not None and res.cert.reasons and res.cert.sampling is None


def test_reports_of_a_front_without_figure_name_no_figure(fronted, tmp_path: Path):
    """No h* (or no point with communication): no figure is drawn, and neither report points to one."""
    _, fa = fronted
    cert = fa.certificate
    s = cert.sampling
    assert s is not None and s.front is not None
    bare = cert.model_copy(update={"sampling": s.model_copy(update={"front": s.front.model_copy(
        update={"h_star": None})})})
    files = write_reports(bare, tmp_path, ["md", "tex"], None, fa.model, fa.loaded.spec)
    assert not any("_front" in p.name for p in files)
    assert "_front" not in (tmp_path / "zhang_tanwani_2019_linear.md").read_text(encoding="utf-8")
    assert "includegraphics" not in (tmp_path / "zhang_tanwani_2019_linear.tex").read_text(encoding="utf-8")


def test_the_top_level_api_takes_full_and_front_and_refuses_what_does_not_fit():
    import certgen

    with pytest.raises(ValueError, match="compare"):
        certgen.analyze(SPECS / "cascade_two_mode.yaml", compare=False, full=True)
    with pytest.raises(ValueError, match="sampled-output-feedback"):
        certgen.analyze(SPECS / "cascade_two_mode.yaml", compare=False, points=500, front=True)
