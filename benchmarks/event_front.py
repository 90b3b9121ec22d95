"""The front of the event rule: certified ADT bound against communication (docs/derivations.md §8).

For each spec and each bound factor F (``design.bound_factor``; F = 1 is ``threshold_floor: d1-d3``, the smallest
bound), ``certgen analyze --no-compare`` designs the largest uniform relative threshold whose bound stays within
F x the smallest, and the event rule runs over the standard scenario (``certgen.simulate.engine.event_scenario``:
four starts on the unit circle, periodic and random switching at 1.01 x the bound, 30 s). The y axis is the
scenario's mean inter-event time per channel over h* (exact by monodromy for linear modes, the simulated
estimate for a mode given by expressions); the horizontal line at 1 is h*. The default factor is marked.

Writes ``docs/event_front.md`` and ``docs/figures/event_front_<spec>.svg`` (``--out`` elsewhere).

    .venv/bin/python benchmarks/event_front.py            # about 6 minutes on 2 cores
    .venv/bin/python benchmarks/event_front.py --quick    # three factors of the linear spec
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

ROOT = Path(__file__).resolve().parents[1]
SPECS = ("zhang_tanwani_2019_linear", "zhang_tanwani_2019")
FACTORS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 6.0)
QUICK = (1.0, 2.0, 3.0)


@dataclass(frozen=True)
class Point:
    spec: str
    factor: float
    bound: float | None
    theta: float | None
    output_mean: float | None
    input_mean: float | None
    output_min: float | None
    input_min: float | None
    h_star: float | None
    seconds: float
    note: str = ""


def run_point(spec: str, factor: float) -> Point:
    from ruamel.yaml import YAML

    from certgen.pipeline.api import run_analysis
    from certgen.pipeline.options import Options
    from certgen.simulate.engine import SimulationError, event_scenario
    from certgen.spec.load import load_data

    t0 = time.perf_counter()
    doc: dict[str, Any] = YAML(typ="safe").load((ROOT / "specs" / f"{spec}.yaml").read_text(encoding="utf-8"))
    design = doc.setdefault("design", {})
    if factor == 1.0:
        design["threshold_floor"] = "d1-d3"
    else:
        design["bound_factor"] = factor
    loaded = load_data(doc, name=f"{spec} (F = {factor:g})")
    analysis = run_analysis(loaded, Options(compare=False, points=2000))
    cert = analysis.certificate
    s = cert.sampling
    assert s is not None
    pb = s.periodic
    hs = [] if pb is None else [v for v in {**pb.h_star_modes, **pb.h_star_estimates}.values() if v is not None]
    if pb is not None and pb.h_star is None and any(sm.nonlinear for sm in analysis.model.sampled):
        from certgen.pipeline.sampled import periodic_baseline

        est = periodic_baseline(analysis.model, certify=True).h_star_estimates
        hs += [v for v in est.values() if v is not None]
    h_star = min(hs) if hs else None
    theta = s.thresholds.theta if s.thresholds is not None else None
    if cert.verdict != "certified":
        return Point(spec, factor, None, theta, None, None, None, None, h_star, time.perf_counter() - t0,
                     "; ".join(cert.reasons))
    try:
        sc = event_scenario(loaded, cert, analysis.model)
    except SimulationError as exc:
        return Point(spec, factor, cert.tau_a_bound, theta, None, None, None, None, h_star,
                     time.perf_counter() - t0, str(exc))
    return Point(spec, factor, cert.tau_a_bound, theta, sc.output_mean, sc.input_mean, sc.output_min, sc.input_min,
                 h_star, time.perf_counter() - t0)


def _f(v: float | None, fmt: str = ".4g") -> str:
    return "–" if v is None else format(v, fmt)


def table(points: list[Point]) -> list[str]:
    from certgen.spec.schema import BOUND_FACTOR

    rows = ["| F | tau_a bound [s] | theta | mean output / input [s] | mean / h* | minimum output / input [s] |",
            "|---|---|---|---|---|---|"]
    for p in points:
        hs = p.h_star
        frac = ("–" if hs is None or p.output_mean is None or p.input_mean is None else
                f"{p.output_mean / hs:.3f} / {p.input_mean / hs:.3f}")
        label = ("1 (d1-d3 floor)" if p.factor == 1.0 else f"{p.factor:g}") + (
            " **default**" if p.factor == BOUND_FACTOR else "")
        rows.append(f"| {label} | {_f(p.bound)} | {_f(p.theta, '.3g')} | {_f(p.output_mean)} / {_f(p.input_mean)} | "
                    f"{frac} | {_f(p.output_min, '.3g')} / {_f(p.input_min, '.3g')} |")
    return rows


def plot(spec: str, points: list[Point], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from certgen.spec.schema import BOUND_FACTOR

    ok = [p for p in points if p.bound is not None and p.output_mean is not None and p.h_star]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for attr, label, marker in (("output_mean", "output channel", "o"), ("input_mean", "input channel", "s")):
        xs = [p.bound for p in ok]
        ys = [getattr(p, attr) / p.h_star for p in ok]  # type: ignore[operator]
        ax.plot(xs, ys, marker=marker, label=label)
    for p in ok:
        if p.factor == BOUND_FACTOR:
            ax.axvline(p.bound, color="grey", linestyle=":", label=f"default (F = {BOUND_FACTOR:g})")
    ax.axhline(1.0, color="black", linewidth=0.8, label="h* (periodic sampling limit)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import LogFormatter

    ax.xaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))
    ax.xaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
    ax.set_xlabel("certified ADT bound tau_a [s]")
    ax.set_ylabel("mean inter-event time / h*")
    ax.set_title(f"{spec}: event rule, standard scenario")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"event_front_{spec}.svg"
    fig.savefig(path, metadata={"Date": None})
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "docs")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    specs = SPECS[:1] if args.quick else SPECS
    factors = QUICK if args.quick else FACTORS
    jobs = [(s, f) for s in specs for f in factors]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_point, *zip(*jobs, strict=True)))
    lines = ["# The event rule's front: certified ADT bound against communication", "",
             "Generated by `benchmarks/event_front.py`; rerun it to refresh. The design is "
             "docs/derivations.md §8, \"Communication against the bound\": for each bound factor F the largest "
             "uniform relative threshold theta whose certified bound stays within F x the smallest (F = 1: the "
             "D1-D3 floor, the smallest bound). Communication is the standard scenario's (docs/petc.md §5) for the "
             "event rule monitored continuously; it has no guaranteed minimum inter-event time (the minima below "
             "are simulated), which is what the fixed-rate rules of docs/front.md add.", ""]
    for spec in specs:
        pts = [p for p in results if p.spec == spec]
        fig = plot(spec, pts, args.out / "figures")
        hs = next((p.h_star for p in pts if p.h_star), None)
        lines += [f"## {spec}", "", f"h* = {_f(hs)} s (the smallest over the modes; exact for linear modes, "
                  "the simulated estimate for a mode given by expressions).", "",
                  f"![event front of {spec}](figures/{fig.name})", ""] + table(pts) + [""]
        notes = [f"- F = {p.factor:g}: {p.note}" for p in pts if p.note]
        lines += notes + ([""] if notes else [])
    text = "\n".join(lines).rstrip() + "\n"
    (args.out / "event_front.md").write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
