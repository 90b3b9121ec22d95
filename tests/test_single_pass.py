"""One analysis reads its spec once and builds its Model once; the reports and the embedded simulation take
both from the Analysis (issue #13). Counted through the two module-level names every caller goes through."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

import certgen.model.core as core
import certgen.pipeline.api as api
import certgen.simulate.engine as engine
import certgen.spec.load as load
from certgen.cli.app import app

SPECS = Path(__file__).resolve().parent.parent / "specs"


def _counting(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    counts = {"load_spec": 0, "build_model": 0}

    def wrap(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def counted(*args: Any, **kwargs: Any) -> Any:
            counts[name] += 1
            return fn(*args, **kwargs)
        return counted

    monkeypatch.setattr(load, "load_spec", wrap("load_spec", load.load_spec))
    counted_build = wrap("build_model", core.build_model)
    monkeypatch.setattr(core, "build_model", counted_build)
    monkeypatch.setattr(api, "build_model", counted_build)
    monkeypatch.setattr(engine, "build_model", counted_build)
    return counts


@pytest.mark.parametrize("spec", ["cascade_two_mode.yaml", "zhang_tanwani_2019_linear.yaml"])
def test_analyze_with_reports_reads_the_spec_once_and_builds_the_model_once(
        spec: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    counts = _counting(monkeypatch)
    res = CliRunner().invoke(app, ["analyze", str(SPECS / spec), "-o", str(tmp_path), "--format", "json,md,tex",
                                   "--no-compare", "--points", "500"])
    assert res.exit_code == 0, res.output
    assert any(tmp_path.glob("*.md")) and any(tmp_path.glob("*.tex"))
    assert counts == {"load_spec": 1, "build_model": 1}


@pytest.mark.parametrize("spec", ["cascade_two_mode.yaml", "zhang_tanwani_2019_linear.yaml"])
def test_each_design_is_computed_once_per_analysis(spec: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every per-block LMI design and every bound search of one analysis is asked for once (the process-wide
    memos of the searches are then only a cross-analysis convenience)."""
    import certgen.design.lyapunov as lyapunov
    import certgen.design.min_bound as mb
    import certgen.design.min_bound_sampled as mbs
    from certgen.pipeline import Options, analyze

    seen: list[tuple[object, ...]] = []
    real = lyapunov.design_lyapunov

    def counted(A: Any, objective: str, vertices: Any = None) -> Any:
        verts = list(vertices) if vertices is not None else [A]
        seen.append((objective, tuple(v.tobytes() for v in verts)))
        return real(A, objective, vertices)

    monkeypatch.setattr(lyapunov, "design_lyapunov", counted)
    searches: list[tuple[object, ...]] = []
    for mod, name in ((mb, "search_min_bound"), (mbs, "search_sampled_min_bound")):
        real_search = getattr(mod, name)

        def wrap(*args: Any, _real: Any = real_search, _name: str = name, **kw: Any) -> Any:
            searches.append((_name, repr(args[1:]), repr(sorted(kw.items()))))
            return _real(*args, **kw)
        monkeypatch.setattr(mod, name, wrap)
    monkeypatch.setattr(mb, "DESIGN_MEMO", {})
    monkeypatch.setattr(mbs, "DESIGN_MEMO", {})
    analyze(SPECS / spec, Options(points=500))
    assert seen and len(seen) == len(set(seen))
    assert searches and len(searches) == len(set(searches))


def test_analyze_with_simulation_and_simulate_read_and_build_once(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    counts = _counting(monkeypatch)
    spec = str(SPECS / "cascade_two_mode.yaml")
    res = CliRunner().invoke(app, ["analyze", spec, "-o", str(tmp_path / "a"), "--format", "md", "--no-compare",
                                   "--points", "500", "--simulate"])
    assert res.exit_code == 0, res.output
    assert counts == {"load_spec": 1, "build_model": 1}
    counts.update(load_spec=0, build_model=0)
    res = CliRunner().invoke(app, ["simulate", spec, "--points", "500", "--t-final", "5"])
    assert res.exit_code == 0, res.output
    assert counts == {"load_spec": 1, "build_model": 1}
