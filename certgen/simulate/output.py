"""Outputs of ``certgen simulate``: the trajectory and event files, the plots (the paper's missing
Figure among them), the terminal summary, the progress bar, the CLI driver and the report embedding
for ``certgen analyze --simulate``. The hybrid solver itself is :mod:`certgen.simulate.engine`.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from certgen.simulate.engine import SimResult

# --- outputs: files, plots, terminal summary ------------------------------------------------------


def _fmt(v: object) -> str:
    return f"{v:.6g}" if isinstance(v, float) else ("-" if v is None else str(v))


def summary_text(res: SimResult) -> str:
    """The statistics as terminal lines (also in stats.json)."""
    st = res.stats
    sw = st["switching"]
    assert isinstance(sw, dict)
    lines = [f"simulated {res.spec_name} ({res.kind}) on [0, {_fmt(st['t_final'])}]: {st['jumps']} jumps, "
             f"{st['samples']} samples",
             f"switching: {sw['kind']}, tau_a = {_fmt(sw['tau_a'])} (certified bound {_fmt(res.tau_a_bound)}), "
             f"N0 = {_fmt(sw['N0'])}, {sw['switches']} switches; {sw['adt_worst_window']}"]
    at = st.get("parameters")
    if isinstance(at, dict):
        lines.append("one member of the family: "
                     + ", ".join(f"{k} = {_fmt(v)}" for k, v in at.items())
                     + " (the certificate covers the whole box; --at NAME=VALUE simulates another member)")
    sampling = st.get("sampling")
    for label, ch in (sampling.items() if isinstance(sampling, dict) else ()):
        lines.append(f"{label} channel: {ch['events']} sampling events, min inter-event time "
                     f"{_fmt(ch['min_inter_event'])}, mean {_fmt(ch['mean_inter_event'])}")
    if "max_events_per_unit_time" in st:
        lines.append(f"most sampling events in a unit time window: {st['max_events_per_unit_time']} "
                     f"(limit {res.options.max_rate:g}; total limit {res.options.max_events})")
    reached = (f"yes, at t = {_fmt(st['reached_origin_at'])}" if st["reached_origin"] else "no")
    lines.append(f"|state| from {_fmt(st['state_norm_initial'])} to {_fmt(st['state_norm_final'])}; reached "
                 f"{res.options.origin_tol:g} of the origin: {reached}")
    hz = st.get("horizon")
    if isinstance(hz, dict) and hz.get("default"):
        lines.append(f"default horizon {_fmt(hz['t_final'])} (first {_fmt(hz['first'])}): " +
                     ("converged to 1e-2 of the initial |state|" if hz["converged"] else "") +
                     (("; " if hz["converged"] else "") + str(hz["note"]) if hz["note"] else ""))
    w = res.w_check
    verdict = "consistent with the certificate" if w.ok else "VIOLATED"
    def worst(v: float, at: tuple[float, int]) -> str:
        return f"{v:.3g} at (t, j) = ({at[0]:.6g}, {at[1]})" if math.isfinite(v) else "none (no such jump)"

    head = (f"W along the solution ({verdict}, relative tolerance {res.options.w_rtol:g}): worst relative increase "
            f"on flows {worst(w.flow_worst, w.flow_at)}; ")
    switches = f"= {w.factor:.6g} W at switches {worst(w.switch_worst, w.switch_at)}"
    if res.kind == "cascade":
        # the cascade's W has no sampling jumps and its constants are a and the bound, not the sampled loop's zeta*
        lines.append(f"{head}worst relative excess of W+ over exp(-2a(zeta - tau_a*)) W {switches} (a the certified "
                     f"rate, tau_a* = {_fmt(w.zeta_star)} the certified bound, zeta = (tau_a* + tau_a) / 2 = "
                     f"{_fmt(w.zeta)})")
    else:
        lines.append(f"{head}worst relative change at sampling jumps {worst(w.sample_worst, w.sample_at)}; worst "
                     f"relative excess of W+ over exp(-2c(zeta - zeta*)) W {switches} (c = c0, zeta* of the sampling "
                     f"rule = {_fmt(w.zeta_star)}, zeta = (zeta* + lambda tau_a) / 2 = {_fmt(w.zeta)})")
    lines.append(res.coverage)
    return "\n".join(lines)


def _figure(rows: int, height: float, ratios: list[float] | None = None) -> tuple[Figure, list[Axes]]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, height), layout="constrained")
    FigureCanvasAgg(fig)  # the Agg canvas, without touching pyplot's global backend
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False, height_ratios=ratios)[:, 0]
    return fig, list(axes)


def _mark_switches(ax: Axes, res: SimResult) -> None:
    """Switches as dotted lines and the active mode as a shaded band (one grey level per mode)."""
    t = res.col("t")
    modes = res.col("mode")
    if t.size:
        edges = [0, *(int(i) + 1 for i in np.nonzero(np.diff(modes))[0]), t.size - 1]
        shades = ("0.93", "0.80", "0.87", "0.74")
        named: set[int] = set()
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            m = int(modes[a])
            # the first band of each mode carries its name, so the legend says which shade is which mode
            label = f"mode {res.mode_names[m]}" if m not in named and m < len(res.mode_names) else None
            named.add(m)
            ax.axvspan(float(t[a]), float(t[b]), color=shades[m % len(shades)], lw=0, zorder=0, label=label)
    for ev in res.events:
        if ev.kind == "switch":
            ax.axvline(ev.t, color="0.5", lw=0.8, ls=":")


def _save(fig: Figure, out: Path, stem: str) -> list[Path]:
    """PNG for the Markdown report and the terminal, PDF and SVG (vector) for the LaTeX report and reviews."""
    paths = [out / f"{stem}.png", out / f"{stem}.pdf", out / f"{stem}.svg"]
    fig.savefig(paths[0], dpi=120)
    # no timestamps or random ids in the vector files, so that a re-run writes the same bytes
    fig.savefig(paths[1], metadata={"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None})
    import matplotlib

    with matplotlib.rc_context({"svg.hashsalt": "certgen"}):  # fixed element ids
        fig.savefig(paths[2], metadata={"Date": None, "Creator": None})
    return paths


def write_plots(res: SimResult, out: Path) -> list[Path]:
    """Plots as PNG, PDF and SVG: the paper's missing Figure (sampled specs), the states, and W with its jumps."""
    paths = []
    t = res.col("t")
    if res.kind != "cascade":
        fig, (a1, a2, a3) = _figure(3, 7.0, [3.0, 3.0, 1.2])
        for ax, err, thr, lab in ((a1, "err_o", "thr_o", ("|y - y_d|", r"$\bar\mu_{o,\sigma}\sqrt{\eta_o}$")),
                                  (a2, "err_c", "thr_c", ("|z - z_d|", r"$\bar\mu_{c,\sigma}\sqrt{\eta_c}$"))):
            e = res.col(err)
            ax.semilogy(t, np.where(e > 0, e, np.nan), lw=0.6, label=lab[0])
            ax.semilogy(t, res.col(thr), lw=1.0, label=lab[1])
            ax.legend(loc="upper right", fontsize=8)
            _mark_switches(ax, res)
        a1.set_title("sampling errors and their event thresholds (log scale)")
        a1.set_ylabel("output channel")
        a2.set_ylabel("input channel")
        a3.step(t, res.col("mode"), where="post")
        a3.set_yticks(range(len(res.mode_names)), res.mode_names)
        a3.set_ylabel("active mode")
        a3.set_xlabel("time t (the spec's time unit)")
        paths += _save(fig, out, "sampling_errors")
    fig, (ax,) = _figure(1, 4.0)
    for c in res.columns:
        if c[0] in "xze" and c[1:].isdigit():
            ax.plot(t, res.col(c), lw=0.8, label=c)
    _mark_switches(ax, res)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    ax.set_xlabel("time t (the spec's time unit)")
    ax.set_ylabel("state components")
    ax.set_title("states along the hybrid solution (modes shaded, switches dotted)")
    paths += _save(fig, out, "states")
    labels = {"sample_o": "output sent", "sample_c": "input sent", "periodic": "periodic sample", "switch": "switch"}
    kinds = [k for k in labels if any(e.kind == k for e in res.events)]
    fig, (aw, ae) = _figure(2, 5.0, [3.0, 0.4 + 0.5 * max(1, len(kinds))])
    W = res.col("W")
    aw.semilogy(t, np.where(W > 0, W, np.nan), lw=0.8, label="W")
    j = res.col("j")
    for ev in res.events:
        if ev.kind == "switch":
            before, after = np.nonzero(j == ev.j)[0], np.nonzero(j == ev.j + 1)[0]
            if before.size and after.size:
                aw.plot([ev.t, ev.t], [W[before[-1]], W[after[0]]], "r-o", ms=3)
    aw.set_title("the hybrid Lyapunov function W along the solution; its jumps at switches in red")
    aw.set_ylabel("W (log scale)")
    if kinds:
        # one row per kind: eventplot puts every row at the same height unless given the offsets
        ae.eventplot([[e.t for e in res.events if e.kind == k] for k in kinds], lineoffsets=list(range(len(kinds))),
                     linelengths=0.8, linewidths=0.4)
        ae.set_yticks(range(len(kinds)), [labels[k] for k in kinds])
        ae.set_ylim(-0.6, len(kinds) - 0.4)
    ae.set_ylabel("jumps")
    ae.set_xlabel("time t (the spec's time unit); one tick per jump")
    paths += _save(fig, out, "lyapunov_W")
    return paths


def _json_safe(v: object) -> object:
    """Standard JSON: non-finite floats (a worst case over no jumps is -inf) become null."""
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer | np.bool_):
        return v.item()
    return v


def write_outputs(res: SimResult, out: Path) -> list[Path]:
    """trajectory.csv, events.csv, stats.json and the PNG plots in ``out`` (created if needed)."""
    out.mkdir(parents=True, exist_ok=True)
    traj = out / "trajectory.csv"
    np.savetxt(traj, res.data, delimiter=",", header=",".join(res.columns), comments="", fmt="%.17g")
    evp = out / "events.csv"
    with evp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "j", "kind", "mode", "to", "lhs", "rhs"])
        for e in res.events:
            w.writerow([repr(e.t), e.j, e.kind, e.mode, e.to, repr(e.lhs), repr(e.rhs)])
    stp = out / "stats.json"
    stats = dict(res.stats, modes=list(res.mode_names), spec=res.spec_name, kind=res.kind)
    stp.write_text(json.dumps(_json_safe(stats), indent=2, sort_keys=True, allow_nan=False) + "\n", encoding="utf-8")
    return [traj, evp, stp, *write_plots(res, out)]


class ProgressBar:
    """A rich progress bar over simulated time on stderr; silent when stderr is not a terminal."""

    def __init__(self) -> None:
        import sys

        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(TextColumn("simulating"), BarColumn(), TextColumn("t = {task.completed:.4g}"),
                                 TimeElapsedColumn(), console=Console(stderr=True),
                                 disable=not sys.stderr.isatty(), transient=True)
        self.task = self.progress.add_task("sim", total=None)

    def __enter__(self) -> ProgressBar:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def __call__(self, t: float, t_final: float) -> None:
        self.progress.update(self.task, completed=min(t, t_final), total=t_final)


