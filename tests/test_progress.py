"""Stage announcements (issue #16): the library reports each costly step to an installed reporter, in the order
the pipeline runs them, and says nothing without one; the CLI shows them only on a terminal."""

from __future__ import annotations

from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.pipeline import Options, analyze
from certgen.pipeline.progress import reporting, stage
from tests.helpers import SPECS


def test_cascade_stages_are_announced_in_pipeline_order() -> None:
    seen: list[str] = []
    with reporting(seen.append):
        analyze(SPECS / "dwell_pair_2.yaml", Options(points=500, compare=True))
    order = ["Lyapunov design and bound search", "grid checks", "exact proofs", "comparisons", "periodic lower bound",
             "dwell-time brackets"]
    idx = [next(i for i, s in enumerate(seen) if s.startswith(o)) for o in order]
    assert idx == sorted(idx), seen
    # without --compare the comparison stages are not entered, so they are not announced
    seen.clear()
    with reporting(seen.append):
        analyze(SPECS / "dwell_pair_2.yaml", Options(points=500, compare=False))
    assert not any(s.startswith(("comparisons", "dwell-time")) for s in seen), seen


def test_no_reporter_means_no_effect_and_the_reporter_is_removed_after_the_block() -> None:
    seen: list[str] = []
    stage("outside")  # no reporter installed: a no-op
    with reporting(seen.append):
        stage("inside")
    stage("after")
    assert seen == ["inside"]


def test_cli_prints_no_progress_when_not_on_a_terminal() -> None:
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "dwell_pair_2.yaml"), "--no-compare", "--points", "500"])
    assert res.exit_code == 0, res.output
    assert "Lyapunov design" not in res.output and "grid checks" not in res.output


def test_the_fork_server_preloads_modules_that_exist() -> None:
    """The fork server ignores a preload that fails to import, which would only make every child import the stack
    again (slower, never wrong); so each name must import here."""
    import importlib

    from certgen.pipeline.background import PRELOAD, mp_context

    for name in PRELOAD:
        importlib.import_module(name)
    assert mp_context().get_start_method() == "forkserver"
