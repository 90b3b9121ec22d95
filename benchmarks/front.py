"""The front of certified ADT bound against communication for the fixed-rate rules (docs/petc.md).

For each spec, the periodic rule (sigma = 0) at tick periods h between 0.05 h* and 0.9 h*, and the periodic
event-triggered rule (PETC, sigma_o = sigma_c = sigma) at three of those h, are certified with
``certify_petc`` (M = 6 clock segments). A periodic rule sends on both channels at every tick, so its mean
and guaranteed minimum inter-event time are both h. A certified PETC rule is run over the standard scenario
(``certgen.simulate.fixed_rate.scenario``, at switching signals with ADT 1.01 x its bound) and its
communication is the smaller of the two channels' mean inter-event times; its guaranteed minimum is still h.

Writes ``docs/front.md`` and ``docs/figures/front_<spec>.{svg,png}`` (``--out`` elsewhere); prints the tables.

    .venv/bin/python benchmarks/front.py            # full run, about 6 minutes on 2 (shared) cores
    .venv/bin/python benchmarks/front.py --quick    # 4 periods, PETC at one h: smoke test, ~3-4 min

``--quick`` writes to a fresh temporary directory (printed) unless ``--out`` is given, so a smoke test leaves
the docs alone; ``--dump``/``--load`` save the raw points as JSON and re-render from them.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import json
import math
import os
import platform
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # two worker processes on two cores: no nested BLAS threads

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPECS = ("zhang_tanwani_2019", "zhang_tanwani_2019_linear")
NODES = 6
#: tick periods as fractions of the reference h* (roughly geometric, so that they spread on the log axes)
FRACTIONS = (0.05, 0.12, 0.25, 0.3, 0.35, 0.45, 0.6, 0.9)  # denser around the knee of the nonlinear spec
PETC_FRACTIONS = (0.12, 0.25, 0.35)
QUICK_FRACTIONS = (0.05, 0.12, 0.25, 0.35)
QUICK_PETC_FRACTIONS = (0.25,)
SIGMAS = (0.02, 0.05, 0.1, 0.2)


# --- worker side ------------------------------------------------------------------------------------


@functools.cache
def _load(spec: str) -> tuple[Any, Any, Any]:
    from certgen.bounds.petc import petc_modes
    from certgen.model.core import build_model, sampled_functions
    from certgen.spec.load import load_spec

    model = build_model(load_spec(ROOT / "specs" / f"{spec}.yaml").spec)
    modes = petc_modes(model)
    if isinstance(modes, str):
        raise RuntimeError(f"{spec}: {modes}")
    return model, modes, [sampled_functions(sm) for sm in model.sampled]


@dataclass
class Point:
    """One rule tried: the certificate's numbers and, for certified PETC rules (and a periodic check), the
    scenario's mean inter-event times per channel."""

    spec: str
    h: float
    frac: float
    sigma: float
    ok: bool = False
    bound: float = math.inf
    a: float = 0.0
    mu: float = math.inf
    solves: int = 0
    certify_s: float = 0.0
    reason: str = ""
    mean_o: float | None = None
    mean_i: float | None = None
    min_o: float | None = None
    min_i: float | None = None
    forced: int = 0
    converged: bool | None = None
    scenario_s: float = 0.0
    pareto: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return "periodic" if self.sigma == 0.0 else "PETC"

    @property
    def mean(self) -> float | None:
        """Communication: the smaller channel mean (periodic: h, by construction)."""
        if self.sigma == 0.0:
            return self.h
        got = [m for m in (self.mean_o, self.mean_i) if m is not None]
        return min(got) if got else None


def run_point(spec: str, h: float, frac: float, sigma: float, simulate: bool) -> Point:
    """Certify one rule; simulate the standard scenario when certified and ``simulate``."""
    from certgen.bounds.petc import PetcRule, certify_petc
    from certgen.errors import NumericalError
    from certgen.simulate.fixed_rate import scenario

    model, modes, fns = _load(spec)
    P = len(modes)
    rule = PetcRule(h, (sigma,) * P, (sigma,) * P)
    pt = Point(spec, h, frac, sigma)
    t0 = time.perf_counter()
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = certify_petc(modes, rule, nodes=NODES)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError, NumericalError) as exc:
        pt.certify_s, pt.reason = time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"
        return pt
    pt.certify_s = time.perf_counter() - t0
    pt.ok, pt.solves, pt.reason = bool(c.ok), c.solves, c.reason
    if c.ok:
        pt.bound, pt.a, pt.mu = float(c.tau_a_bound), float(c.a), float(c.mu)
    if c.ok and simulate:
        t1 = time.perf_counter()
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = scenario(fns, model.n_c, rule, c.tau_a_bound)
        pt.scenario_s = time.perf_counter() - t1
        pt.mean_o, pt.mean_i, pt.min_o, pt.min_i = sc.output_mean, sc.input_mean, sc.output_min, sc.input_min
        pt.forced, pt.converged = sc.forced, sc.converged
    return pt


# --- parent side ------------------------------------------------------------------------------------


@dataclass
class Reference:
    """h* of each linear mode and the reference used for the fractions and the y axis."""

    per_mode: list[tuple[str, float]]
    value: float
    label: str
    note: str


def reference(spec: str) -> Reference:
    from certgen.bounds.periodic_sampling import hstar

    model, _, _ = _load(spec)
    per = [(sm.name, float(hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0])) for sm in model.sampled if sm.linear is not None]
    nonlin = [sm.name for sm in model.sampled if sm.linear is None]
    if not per:
        return Reference([], 1.0, "h_ref = 1 s", "every mode is nonlinear: no exact h*, 1 s is used")
    name, val = min(per, key=lambda t: t[1])
    if nonlin:
        label = f"h* = {val:.3f} s (of {name}; {', '.join(nonlin)} nonlinear, reference only)"
        note = (f"{', '.join(nonlin)} is nonlinear (no exact h*), so the reference h* is {name}'s exact "
                f"h* = {val:.4f} s ({name} is the only linear mode)")
    else:
        label = f"h* = min_p h*_p = {val:.3f} s ({name})"
        note = (f"both modes are linear; the reference h* is the smaller exact h*, {name}'s {val:.4f} s (" +
                ", ".join(f"{n}: {v:.4f} s" for n, v in per) + ")")
    return Reference(per, val, label, note)


def mark_pareto(points: list[Point]) -> None:
    """Non-dominated certified points: no other has bound <= and mean >= with one strict (lower bound and
    sparser communication are both better)."""
    cert = [p for p in points if p.ok and p.mean is not None]
    for p in cert:
        assert p.mean is not None
        p.pareto = not any(q is not p and q.mean is not None and q.bound <= p.bound and q.mean >= p.mean
                           and (q.bound < p.bound or q.mean > p.mean) for q in cert)


def periodic_best_at(points: list[Point], bound: float) -> float | None:
    """The largest h among the certified periodic points with a bound <= ``bound`` (the computed staircase)."""
    got = [p.h for p in points if p.ok and p.sigma == 0.0 and p.bound <= bound]
    return max(got) if got else None


def periodic_mean_at(points: list[Point], bound: float) -> float | None:
    """The periodic front's h at a given bound by log-log interpolation between neighbouring certified periodic
    points (an estimate of the continuous front between the computed periods); None outside their range."""
    per = sorted((p.bound, p.h) for p in points if p.ok and p.sigma == 0.0 and p.bound > 0)
    for (b0, h0), (b1, h1) in zip(per, per[1:], strict=False):
        if b0 <= bound <= b1:
            if b1 == b0:
                return max(h0, h1)
            t = (math.log(bound) - math.log(b0)) / (math.log(b1) - math.log(b0))
            return math.exp((1 - t) * math.log(h0) + t * math.log(h1))
    return None


def compare(points: list[Point]) -> list[tuple[Point, float | None, float | None]]:
    """Each certified PETC point with the staircase and the interpolated periodic h at its bound."""
    out = []
    for p in sorted((q for q in points if q.sigma > 0 and q.ok and q.mean is not None), key=lambda q: (q.h, q.sigma)):
        out.append((p, periodic_best_at(points, p.bound), periodic_mean_at(points, p.bound)))
    return out


def _f(x: float | None, d: int = 3) -> str:
    if x is None:
        return "–"
    if not math.isfinite(x):
        return "∞"
    return f"{x:.{d}g}" if abs(x) < 1e-3 or abs(x) >= 1e4 else f"{x:.{d}f}"


def _why(p: Point) -> str:
    """Short reason of a failed certificate."""
    if p.reason.startswith("mode ") and "no clock-dependent" in p.reason:
        return f"no Lyapunov function found in {p.reason.split(':')[0][5:]}"
    return p.reason


def table(points: list[Point], ref: Reference) -> list[str]:
    hs = ref.value
    rows = ["| kind | h [s] | h / h* | sigma | tau_a bound [s] | rate a [1/s] | mean inter-event time [s] "
            "| mean / h* | channels y, u [s] | guaranteed minimum [s] | Pareto | certify [s] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in sorted(points, key=lambda q: (q.sigma > 0, q.h, q.sigma)):
        if not p.ok:
            rows.append(f"| {p.kind} | {p.h:.4f} | {p.frac:.2f} | {p.sigma:g} | not certified ({_why(p)}) | – | – "
                        f"| – | – | – | – | {p.certify_s:.1f} |")
            continue
        m = p.mean
        ch = "h, h (by construction)" if p.sigma == 0.0 else f"{_f(p.mean_o)}, {_f(p.mean_i)}"
        rows.append(f"| {p.kind} | {p.h:.4f} | {p.frac:.2f} | {p.sigma:g} | {p.bound:.3f} | {p.a:.3g} | {_f(m)} "
                    f"| {_f(None if m is None else m / hs)} | {ch} | {p.h:.4f} | {'**yes**' if p.pareto else 'no'} "
                    f"| {p.certify_s:.1f} |")
    return rows


ZOOM_MAX = 25.0  # s: the right panel shows the rules with a practical bound


def _zoom_max(points: list[Point]) -> float:
    """Right end of the zoom: ZOOM_MAX, or further to keep every certified periodic point in it."""
    return max([ZOOM_MAX] + [p.bound for p in points if p.ok and p.sigma == 0.0])


def _panel(ax: Any, points: list[Point], ref: Reference, zoom: bool) -> None:
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator

    zmax = _zoom_max(points)
    hs = ref.value
    per = sorted((p for p in points if p.ok and p.sigma == 0.0), key=lambda p: p.h)
    nc = [p for p in points if p.sigma == 0.0 and not p.ok]
    lab = "periodic (σ = 0): mean = guaranteed minimum = h"
    if nc:
        lab += f"\n  (not certified at {', '.join(f'{p.frac:g}' for p in sorted(nc, key=lambda q: q.h))} h*)"
    ax.plot([p.bound for p in per], [p.h / hs for p in per], "-o", color="tab:blue", lw=2, ms=6, zorder=3, label=lab)
    for k, p in enumerate(per):
        if not zoom and 0 < k < len(per) - 1:
            continue  # crowded on the full range: labelled in the zoom
        first = k == 0  # the lowest point: label it to the right, clear of the y tick labels
        ax.annotate(f"{p.frac:g} h*", (p.bound, p.h / hs), textcoords="offset points",
                    xytext=(7, -3) if first else (-7, 3), ha="left" if first else "right", fontsize=8,
                    color="tab:blue")
    markers = ("s", "^", "D", "v", "P")
    colours = ("tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
    for j, h in enumerate(sorted({p.h for p in points if p.sigma > 0})):
        grp = sorted((p for p in points if p.sigma > 0 and p.h == h and p.ok and p.mean is not None),
                     key=lambda p: p.sigma)
        fails = [p.sigma for p in points if p.sigma > 0 and p.h == h and not p.ok]
        lab = f"PETC at h = {h:.3f} s ({h / hs:.2f} h*), σ_o = σ_c = σ"
        if fails:
            lab += f"\n  (σ = {', '.join(f'{s:g}' for s in sorted(fails))} not certified)"
        c, mk = colours[j % 5], markers[j % 5]
        if not grp:
            ax.plot([], [], mk, color=c, label=lab)
            continue
        chain = [p for p in per if p.h == h] + grp
        ax.plot([p.bound for p in chain], [(p.mean or p.h) / hs for p in chain], ":", color=c, lw=1)
        ax.plot([p.bound for p in grp], [(p.mean or p.h) / hs for p in grp], mk, color=c, ms=8, mec="black",
                mew=0.6, ls="none", zorder=4, label=lab)
        for p in grp:
            if (p.bound > zmax) == zoom:
                continue  # each point is labelled in one panel: the zoom, or the full range beyond it
            ax.annotate(f"σ={p.sigma:g}", (p.bound, (p.mean or p.h) / hs), textcoords="offset points",
                        xytext=(6, -11), fontsize=8, color=c)
    ax.axhline(1.0, color="gray", ls="--", lw=1.2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    shown = [p for p in points if p.ok and (not zoom or p.bound <= zmax)]
    bounds = [p.bound for p in shown] or [1.0]
    ax.set_xlim(min(bounds) / (1.15 if zoom else 1.5), max(bounds) * (1.5 if zoom else 3.0))
    if not zoom:
        ax.axvspan(ax.get_xlim()[0], zmax, color="0.85", alpha=0.35, lw=0, zorder=0)
        ax.text(zmax / 1.08, 0.82, "zoomed\nat right", transform=ax.get_xaxis_transform(), ha="right",
                va="top", fontsize=8, color="dimgray")
    means = [(p.mean or p.h) / hs for p in shown] + [1.0]
    ax.set_ylim(min(means) / 1.4, max(means) * 1.5)
    ax.text(ax.get_xlim()[0] * 1.05, 1.04, ref.label, color="dimgray", fontsize=8.5, va="bottom")
    plain = FuncFormatter(lambda v, _pos: f"{v:g}")
    ticks_x = (2, 3, 4, 5, 7, 10, 15, 20, 30) if zoom else (1, 3, 10, 30, 100, 300, 1000, 3000, 10000, 30000)
    lo_x, hi_x = ax.get_xlim()
    ax.xaxis.set_major_locator(FixedLocator([t for t in ticks_x if lo_x <= t <= hi_x]))
    ax.xaxis.set_major_formatter(plain)
    ax.xaxis.set_minor_formatter(NullFormatter())
    lo, hi = ax.get_ylim()
    ax.yaxis.set_major_locator(FixedLocator([t for t in (0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1, 1.5, 2, 3)
                                             if lo <= t <= hi]))
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("certified ADT bound τ_a [s]"
                  + (f" (zoom: bound ≤ {zmax:.0f} s)" if zoom else " (all certified rules)"))
    ax.set_ylabel(f"mean inter-event time / h*   (h* = {hs:.3f} s)")

    def to_s(y: Any) -> Any:
        return np.asarray(y, dtype=float) * hs

    def from_s(t: Any) -> Any:
        return np.asarray(t, dtype=float) / hs

    sec = ax.secondary_yaxis("right", functions=(to_s, from_s))
    sec.set_ylabel("mean inter-event time [s]")
    sec.yaxis.set_major_locator(FixedLocator([t for t in (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
                                              if lo * hs <= t <= hi * hs]))
    sec.yaxis.set_minor_locator(NullLocator())
    sec.yaxis.set_major_formatter(plain)
    ax.grid(True, which="both", alpha=0.25)


def plot(spec: str, points: list[Point], ref: Reference, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a_full, a_zoom) = plt.subplots(1, 2, figsize=(14.0, 6.2), dpi=110)
    _panel(a_full, points, ref, zoom=False)
    _panel(a_zoom, points, ref, zoom=True)
    a_full.legend(fontsize=8, loc="lower right", framealpha=0.92)
    fig.suptitle(f"{spec}: fixed-rate rules, certified ADT bound vs mean inter-event time "
                 f"(M = {NODES} clock segments)", fontsize=11)
    fig.text(0.5, 0.01, "PETC: the smaller channel mean over the standard scenario (4 initial states, 30 s, switching "
             "at ADT 1.01 × the bound; a bound > 30 s means no switch in it). Every rule's guaranteed minimum "
             "inter-event time is h.", ha="center", fontsize=8, color="dimgray")
    fig.tight_layout(rect=(0, 0.03, 1, 0.97))
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"front_{spec}.svg", out_dir / f"front_{spec}.png"]
    for pth in paths:
        fig.savefig(pth)
    plt.close(fig)
    return paths


def findings(points: list[Point], ref: Reference) -> list[str]:
    """Data-driven sentences: the Pareto set, and each PETC point against the periodic front at its bound."""
    hs = ref.value
    par = sorted((p for p in points if p.pareto), key=lambda p: p.bound)
    kinds = {p.kind for p in par}
    desc = ", ".join(f"{p.kind} h = {p.h:.3f} s" + (f" σ = {p.sigma:g}" if p.sigma else "") for p in par)
    out = [f"Pareto-optimal ({len(par)} of {sum(p.ok for p in points)} certified): {desc}. "
           + ("Only periodic rules are on the front." if kinds == {"periodic"}
              else "Only PETC rules are on the front." if kinds == {"PETC"} else "Both kinds are on the front.")]
    lines = []
    for p, best, interp in compare(points):
        assert p.mean is not None
        txt = (f"h = {p.h:.3f} s, σ = {p.sigma:g}: bound {p.bound:.2f} s, mean {p.mean:.3f} s "
               f"({p.mean / p.h:.2f} h, {p.mean / hs:.2f} h*); ")
        txt += ("no periodic rule computed has a bound this low" if best is None else
                f"best periodic rule computed with bound ≤ it: h = {best:.3f} s ({p.mean / best:.2f}×)")
        if interp is not None:
            txt += f"; interpolated periodic front: h ≈ {interp:.3f} s ({p.mean / interp:.2f}×)"
        lines.append(txt)
    if lines:
        out += ["", "Each certified PETC rule against the periodic rules at its own bound (ratio = PETC mean / "
                "periodic h; above 1 PETC communicates less for the same certified bound):", ""]
        out += [f"- {x}" for x in lines]
    return out


def write_doc(path: Path, results: dict[str, list[Point]], refs: dict[str, Reference], runtime: list[str],
              quick: bool) -> None:
    figs = "figures"
    md = ["# The front: certified ADT bound against communication for fixed-rate rules", "",
          "Generated by `benchmarks/front.py`" + (" (--quick)" if quick else "") + "; rerun it to refresh. "
          "The rules and the certificate are those of docs/petc.md.", "",
          "**How.** For each spec, the tick period h runs over "
          f"{', '.join(f'{f:g}' for f in (QUICK_FRACTIONS if quick else FRACTIONS))} of the reference h*. At each "
          "h the periodic rule (σ_o = σ_c = 0 in every mode) is certified with `certify_petc(modes, rule, "
          f"nodes={NODES})`; its ADT bound is the smallest the search finds (rate at 0.4 and 0.7 of the "
          "ceiling, bisection on ln μ). A periodic rule sends both channels at every tick, so its mean "
          "inter-event time is h and its guaranteed minimum is h. At "
          f"{', '.join(f'{f:g}' for f in (QUICK_PETC_FRACTIONS if quick else PETC_FRACTIONS))} h* the PETC rule "
          f"with σ_o = σ_c = σ ∈ {{{', '.join(f'{s:g}' for s in SIGMAS)}}} (the same σ in every mode) is "
          "certified the same way; where certified, `certgen.simulate.fixed_rate.scenario` runs it from four "
          "initial states on the unit circle for 30 s under two switching signals with ADT 1.01 × its bound "
          "(periodic and random; forced transmissions at switches are not counted), and the communication "
          "is the smaller of the two channels' mean inter-event times (the worse signal counts). Its "
          "guaranteed minimum is still h: PETC only skips ticks. A point is Pareto-optimal when no other "
          "certified rule of the same spec has both a bound ≤ and a mean ≥ (one strictly). The y axis is the "
          "mean inter-event time divided by the reference h*, the largest period at which the reference mode's "
          "loop is stable under periodic sampling (exact, by monodromy, `hstar`); the horizontal line at 1 is h*. "
          "The bound's certified rate and switch gain (μ) are re-verified from the returned matrices, status "
          "`passed` as in docs/petc.md §3.", ""]
    for spec, pts in results.items():
        ref = refs[spec]
        md += [f"## {spec}", "", f"Spec `specs/{spec}.yaml`: {ref.note}.", "",
               f"![front of {spec}]({figs}/front_{spec}.png)", "",
               f"([SVG]({figs}/front_{spec}.svg))", ""]
        md += table(pts, ref)
        md += [""] + findings(pts, ref) + [""]
    md += ["## What it shows", ""] + summary(results, refs) + ["", "Caveats: the bound is that of one "
           f"sufficient certificate (M = {NODES} clock segments, a quadratic X_p(s) piecewise linear in the clock), "
           "so \"not certified\" does not mean unstable" + (
               " (the periodic rule fails at 0.9 h* although h < h* makes each linear mode's sampled loop stable)"
               if any(p.sigma == 0 and not p.ok and p.frac == 0.9 for ps in results.values() for p in ps) else "")
           + "; the PETC means come from one standard scenario, not from a "
           "guarantee; and the comparison uses the smaller of the two channels' means.", "",
           "## Runtime", ""] + runtime + [""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(md), encoding="utf-8")


def summary(results: dict[str, list[Point]], refs: dict[str, Reference]) -> list[str]:
    """The doc's conclusions, computed from the points (so that a rerun cannot contradict its own text)."""
    out: list[str] = []
    in_range_all: list[float] = []
    for spec, pts in results.items():
        hs = refs[spec].value
        per = [p for p in pts if p.ok and p.sigma == 0.0]
        if not per:
            out.append(f"- **{spec}**: no periodic rule certified.")
            continue
        b_max = max(p.bound for p in per)
        h_max = max(p.h for p in per)
        cmp = compare(pts)
        inside = [(p, i) for p, _, i in cmp if i is not None and p.mean is not None]
        beyond = [p for p, _, _ in cmp if p.bound > b_max]
        ratios = [p.mean / i for p, i in inside if p.mean is not None]
        in_range_all += ratios
        txt = (f"- **{spec}**: periodic rules certified up to h = {h_max:.3f} s ({h_max / hs:.2f} h*), bound "
               f"{min(p.bound for p in per):.2f}–{b_max:.2f} s")
        nc = sorted((p for p in pts if p.sigma == 0.0 and not p.ok), key=lambda q: q.h)
        if nc:
            txt += (f"; not certified at {', '.join(f'{p.frac:g} h*' for p in nc)} ("
                    + "; ".join(_why(p) for p in nc) + ")")
        txt += ". "
        if ratios:
            n_par = sum(1 for p, _ in inside if p.pareto)
            txt += (f"The {len(inside)} PETC rules whose bound falls in that range reach {min(ratios):.2f}–"
                    f"{max(ratios):.2f}× the interpolated periodic front's h at the same bound")
            txt += (f" ({n_par} of them are marked Pareto-optimal only against the computed periods, which are "
                    "discrete)" if n_par else "") + ". "
        dominated = [p for p in beyond if p.mean is not None and p.mean <= h_max]
        if dominated:
            txt += (f"{len(dominated)} PETC rule(s) (σ = {', '.join(sorted({f'{p.sigma:g}' for p in dominated}))}) "
                    f"have bounds above every periodic bound but means ≤ {h_max:.3f} s: the periodic rule at "
                    f"{h_max:.3f} s dominates them (lower bound, sparser communication). ")
        ext = [p for p in beyond if p not in dominated and p.mean is not None]
        if ext:
            mb = max(ext, key=lambda p: p.mean or 0.0)
            assert mb.mean is not None
            quiet = mb.bound / 1.01 > 30.0
            txt += (f"{len(ext)} PETC rule(s) (σ = {', '.join(sorted({f'{p.sigma:g}' for p in ext}))}) extend the "
                    f"front past the largest certified periodic h, at bounds {min(p.bound for p in ext):.0f}–"
                    f"{max(p.bound for p in ext):.0f} s: the best, h = {mb.h:.3f} s σ = {mb.sigma:g}, has mean "
                    f"{mb.mean:.3f} s = {mb.mean / h_max:.2f}× that h, but its certified decay rate is only "
                    f"{mb.a:.1e} /s (bound = ln μ / a, μ = {mb.mu:.2f})")
            txt += (f", and with switching at ADT 1.01 × {mb.bound:.0f} s the 30 s scenario has no switch, so "
                    f"its mean is that of {_load(spec)[0].sampled[0].name} alone." if quiet else ".")
        out.append(txt)
    if in_range_all:
        cert = [p for ps in results.values() for p in ps if p.ok]
        rates = "; ".join(f"σ = {sg:g}: a = {min(p.a for p in cert if p.sigma == sg):.2g}–"
                          f"{max(p.a for p in cert if p.sigma == sg):.2g} /s"
                          for sg in sorted({p.sigma for p in cert}))
        mus = f"{min(p.mu for p in cert):.2f}–{max(p.mu for p in cert):.2f}"
        verdict = ("**The periodic rule is Pareto-best** wherever both kinds are certified: at an equal certified "
                   f"bound no PETC rule here reaches the periodic front (at most {max(in_range_all):.2f}×), so "
                   "sampling slower without triggering buys more communication than triggering at a faster tick, "
                   "and its mean (h) is guaranteed instead of measured on one scenario. Raising σ shrinks the "
                   f"certified rate ({rates}) while the switch gain stays at μ = {mus}, so the bound ln μ / a "
                   "grows much faster than the mean inter-event time; PETC extends the front past the largest "
                   "certified periodic h only at the bounds listed above."
                   if max(in_range_all) < 1.0 else
                   f"PETC reaches up to {max(in_range_all):.2f}× the interpolated periodic front at an equal bound: "
                   "where that exceeds 1, PETC is Pareto-better than the periodic rule.")
        out += ["", verdict]
    for spec, pts in results.items():
        rec = [p for p in pts if p.ok and p.sigma == 0.0 and abs(p.frac - 0.35) < 1e-12]
        if rec and spec == "zhang_tanwani_2019":
            out += ["", f"The rule recommended in docs/petc.md §4 for {spec} (periodic, 0.35 h* = {rec[0].h:.3f} s, "
                    f"bound 8.83 s there) certifies here with bound {rec[0].bound:.2f} s: the recommendation's search "
                    "is given a target (4 × the event rule's bound at the time; now 3 × the smallest event-rule "
                    "bound) and stops at the first verified bound under it, "
                    "while this benchmark runs the full ln μ bisection."]
    return out


def compute(quick: bool, workers: int) -> tuple[dict[str, Reference], dict[str, list[Point]], list[str]]:
    """h*, every certify call (and scenario) in a pool of ``workers`` processes, and the runtime note."""
    fracs = QUICK_FRACTIONS if quick else FRACTIONS
    pfracs = QUICK_PETC_FRACTIONS if quick else PETC_FRACTIONS
    t_all = time.perf_counter()
    refs: dict[str, Reference] = {}
    for spec in SPECS:
        t0 = time.perf_counter()
        refs[spec] = reference(spec)
        print(f"{spec}: {refs[spec].note} [{time.perf_counter() - t0:.1f} s]", flush=True)
    t_ref = time.perf_counter() - t_all
    tasks: list[tuple[str, float, float, float, bool]] = []
    for spec in SPECS:  # the nonlinear spec first: its certify calls are the slowest
        hs = refs[spec].value
        for f in fracs:
            tasks.append((spec, f * hs, f, 0.0, False))
        for f in pfracs:
            tasks += [(spec, f * hs, f, s, True) for s in SIGMAS]
    results: dict[str, list[Point]] = {s: [] for s in SPECS}
    t_pool = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as ex:
        futs = {ex.submit(run_point, *t): t for t in tasks}
        # one cheap call (the linear spec's periodic rule at 0.25 h*) again, in whichever worker is free at the
        # end: is the search reproducible across processes?
        rep_task = next(t for t in tasks if t[0] == SPECS[-1] and t[3] == 0.0 and t[2] == 0.25)
        futs[ex.submit(run_point, *rep_task)] = ("repeat",) + rep_task[1:]
        repeat: Point | None = None
        for k, fu in enumerate(as_completed(futs), 1):
            p = fu.result()
            if futs[fu][0] == "repeat":
                repeat = p
                print(f"  [repeat] {p.spec} h = {p.h:.4f} s: bound {p.bound!r} [{p.certify_s:.1f} s]", flush=True)
                continue
            results[p.spec].append(p)
            what = (f"bound {p.bound:.3f} s" if p.ok else f"not certified: {p.reason[:70]}")
            sim = f", mean y {_f(p.mean_o)} s, u {_f(p.mean_i)} s [{p.scenario_s:.1f} s]" if p.scenario_s else ""
            print(f"  [{k:2d}/{len(tasks) + 1}] {p.spec} h = {p.h:.4f} s ({p.frac:g} h*), sigma = {p.sigma:g}: {what} "
                  f"[{p.certify_s:.1f} s, {p.solves} SDPs]{sim} ({time.perf_counter() - t_all:.0f} s)", flush=True)
    t_pool = time.perf_counter() - t_pool
    wall = time.perf_counter() - t_all
    allp = [p for ps in results.values() for p in ps]
    cert_s = [p.certify_s for p in allp]
    sim_s = [p.scenario_s for p in allp if p.scenario_s]
    try:
        load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        load = "n/a"
    nv = {s: [len(m.flow_vertices()) for m in _load(s)[1]] for s in SPECS}
    from certgen.bounds.petc import certify_petc

    defaults = {k: v.default for k, v in inspect.signature(certify_petc).parameters.items()
                if k in ("rate_steps", "fractions", "ln_mu_tol")}
    first = next(p for p in results[rep_task[0]] if p.h == rep_task[1] and p.sigma == rep_task[3])
    if repeat is None:
        reproducible = "the repeat check did not run."
    elif repeat.ok == first.ok and repeat.bound == first.bound:
        reproducible = (f"its bounds do not: one call ({first.spec}, h = {first.h:.4f} s, periodic) run "
                        f"again in a worker process gave the same bound to the last bit ({first.bound!r} s).")
    else:
        reproducible = (f"**its bounds did too**: one call ({first.spec}, h = {first.h:.4f} s) run again "
                        f"gave {repeat.bound!r} s against {first.bound!r} s.")
    runtime = [
        f"Computation {wall:.0f} s wall ({'--quick: ' if quick else ''}h* {t_ref:.1f} s; {len(tasks)} certify "
        f"calls on {workers} worker processes {t_pool:.0f} s). Certify calls took "
        f"{min(cert_s):.1f}–{max(cert_s):.1f} s each, {sum(cert_s):.0f} s of CPU-process time in total; scenario "
        "runs " + (f"{min(sim_s):.1f}–{max(sim_s):.1f} s each, {sum(sim_s):.0f} s in total." if sim_s else "none."),
        "",
        "Per spec: " + "; ".join(
            f"{s}: {sum(p.certify_s for p in results[s]):.0f} s over {len(results[s])} certify calls "
            f"(median {float(np.median([p.certify_s for p in results[s]])):.1f} s; flow vertices per mode "
            f"{', '.join(map(str, nv[s]))})" for s in SPECS) + ". "
        "A certified rule costs 25–30 SDP solves (rate bisection per mode, then ln μ bisection at two rates); "
        "a rule with no Lyapunov function in some mode fails at its first solve and is cheap. The nonlinear "
        "spec costs more per call because each flow vertex of its polytopic enclosure adds a flow LMI at both "
        "ends of each clock segment.",
        "",
        f"Machine: nproc {os.cpu_count()}, Python {platform.python_version()}, load average {load} at the end"
        + (" (more than the 2 workers: the machine was shared with other work, which slows the calls)"
           if load != "n/a" and float(load.split(",")[0]) > workers + 0.5 else "")
        + ". The search's wall time varies with the load; " + reproducible,
        "",
        f"Search settings: `certify_petc` with nodes = {NODES} and its defaults "
        + ", ".join(f"{k} = {v}" for k, v in defaults.items())
        + ". The bounds are the best this search finds, not the certificate's optimum: a finer search (more "
        "rate bisection steps, more rate fractions) can lower them, and a change of these defaults moves "
        "every row.",
    ]
    return refs, results, runtime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="4 periods, PETC at one h (smoke test)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dump", type=Path, default=None, help="also save the raw points as JSON here")
    ap.add_argument("--load", type=Path, default=None,
                    help="re-render the tables, doc and figures from a --dump file instead of computing")
    ap.add_argument("--out", type=Path, default=None,
                    help="directory for front.md and figures/ (default: docs; with --quick a temporary directory)")
    args = ap.parse_args()
    out = args.out or (Path(tempfile.mkdtemp(prefix="front_quick_")) if args.quick else ROOT / "docs")
    if args.load is not None:
        raw = json.loads(args.load.read_text(encoding="utf-8"))
        quick = bool(raw["quick"])
        refs = {k: Reference(**v) for k, v in raw["refs"].items()}
        results = {k: [Point(**d) for d in v] for k, v in raw["results"].items()}
        runtime = list(raw["runtime"])
    else:
        quick = args.quick
        refs, results, runtime = compute(quick, args.workers)
    if args.dump is not None:
        args.dump.write_text(json.dumps({"quick": quick, "refs": {k: asdict(v) for k, v in refs.items()},
                                         "results": {k: [asdict(p) for p in v] for k, v in results.items()},
                                         "runtime": runtime}, indent=1), encoding="utf-8")
    for spec in SPECS:
        mark_pareto(results[spec])
    fig_paths = []
    for spec in SPECS:
        fig_paths += plot(spec, results[spec], refs[spec], out / "figures")
    doc = out / "front.md"
    write_doc(doc, results, refs, runtime, quick)
    for spec in SPECS:
        print(f"\n## {spec} ({refs[spec].note})\n")
        print("\n".join(table(results[spec], refs[spec])))
        print()
        print("\n".join(findings(results[spec], refs[spec])))
    print("\n" + "\n".join(summary(results, refs)))
    print("\n" + "\n".join(runtime))
    print(f"\nwrote {doc} and " + ", ".join(str(p) for p in fig_paths))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
