"""``certgen sweep``: the thin command over :mod:`certgen.pipeline.sweep` (table, figure, cache, summary)."""

from __future__ import annotations

from pathlib import Path

import typer

from certgen.errors import ExitCode, SpecError
from certgen.numeric import fmt_up


def run_sweep_command(spec: Path, params: list[str], out: Path | None, points: int, compare: bool,
                      jobs: int, scheduler: str | None = None) -> ExitCode:
    """Run the sweep, write ``<stem>_sweep.csv`` (and ``.parquet`` with pyarrow), ``<stem>_sweep.png`` and
    ``.svg`` and the point cache into ``out`` (default ``<stem>_sweep/``), print one summary, return the worst
    point's exit code (0 all certified, 1 some not certified, 2 bad input, 3 failure)."""
    from certgen.pipeline.executor import SchedulerError
    from certgen.pipeline.sweep import parse_axis, run_sweep, write_csv, write_parquet
    from certgen.report import report_stem
    from certgen.report.sweep_figure import write_figure

    try:
        axes = [parse_axis(p) for p in params]
        from certgen.spec.load import load_spec

        # without the family: a spec whose box cannot be certified as a whole (a ranged jump map, C or K) still
        # sweeps, each point at fixed values
        stem = report_stem(load_spec(spec, with_family=False).spec.name)
        folder = out if out is not None else Path(f"{stem}_sweep")
        sweep = run_sweep(spec, axes or None, folder / "cache", points, compare, jobs, scheduler=scheduler)
    except SpecError as exc:
        typer.echo(f"bad input: {exc.render()}", err=True)
        return ExitCode.SPEC
    except SchedulerError as exc:
        typer.echo(f"bad input: {exc}", err=True)
        return ExitCode.SPEC
    folder.mkdir(parents=True, exist_ok=True)
    written = [write_csv(sweep, folder / f"{stem}_sweep.csv")]
    pq = write_parquet(sweep, folder / f"{stem}_sweep.parquet")
    if pq is not None:
        written.append(pq)
    written += write_figure(sweep, folder / f"{stem}_sweep")
    names = [ax.name for ax in sweep.axes]
    rows = sweep.rows
    cert = [r for r in rows if r.outcome == "certified" and r.tau_a_bound is not None]
    cached = sum(r.cached for r in rows)
    typer.echo(f"{sweep.spec_name}: {len(rows)} points over {' x '.join(names)} ({cached} from the cache); "
               f"{len(cert)} certified. Each certificate holds at its own parameter values only.")
    if cert:
        lo = min(cert, key=lambda r: r.tau_a_bound or 0.0)
        hi = max(cert, key=lambda r: r.tau_a_bound or 0.0)

        def at(r: object) -> str:
            return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, r.values, strict=True))  # type: ignore[attr-defined]

        typer.echo(f"smallest bound tau_a > {fmt_up(lo.tau_a_bound or 0.0, 6)} at {at(lo)}; largest "
                   f"{fmt_up(hi.tau_a_bound or 0.0, 6)} at "
                   f"{at(hi)}")
    bad = [r for r in rows if r.outcome != "certified"]
    if bad:
        r = bad[0]
        where = ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, r.values, strict=True))
        typer.echo(f"{len(bad)} points not certified; the first at {where}: {r.outcome}: {r.detail}")
    for p in written:
        typer.echo(f"wrote {p}")
    return sweep.code
