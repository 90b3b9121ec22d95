"""The figure of a sweep: the certified bound against one parameter, or a heat map over two (matplotlib).

Points that are not certified are marked, never left blank: a red cross on the one-parameter plot, a hatched
grey cell on the heat map, so that a reader sees where the certificate breaks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


def write_figure(sweep: Any, stem: Path) -> list[Path]:
    """``<stem>.png`` and ``<stem>.svg`` of ``sweep`` (a :class:`certgen.pipeline.sweep.Sweep` with one or two
    axes; more axes: nothing is drawn). Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    axes = sweep.axes
    if len(axes) not in (1, 2):
        return []
    units = dict(sweep.units)
    box = {n: (lo, hi) for n, lo, hi in sweep.box}
    tu = f" ({sweep.time_unit})" if sweep.time_unit else ""

    def label(name: str) -> str:
        return f"{name} ({units[name]})" if name in units else name

    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    ok = [r.outcome == "certified" and r.tau_a_bound is not None for r in sweep.rows]
    if len(axes) == 1:
        xs = [r.values[0] for r in sweep.rows]
        good = [(x, r.tau_a_bound) for x, r, o in zip(xs, sweep.rows, ok, strict=True) if o]
        bad = [x for x, o in zip(xs, ok, strict=True) if not o]
        if good:
            ax.plot([g[0] for g in good], [g[1] for g in good], "o-", color="#1f5fa8", ms=3,
                    label="certified ADT bound")
            if all(g[1] > 0 for g in good):
                ax.set_yscale("log")
        if bad:
            top = max((g[1] for g in good), default=1.0)
            ax.plot(bad, [top] * len(bad), "x", color="#c0392b", ms=7, label="not certified")
        if axes[0].name in box:
            ax.axvspan(*box[axes[0].name], color="#f0c419", alpha=0.15, label="declared range")
        ax.set_xlabel(label(axes[0].name))
        ax.set_ylabel(f"certified tau_a bound{tu}")
        ax.legend(loc="best")
    else:
        nx, ny = len(axes[0].values), len(axes[1].values)
        z = np.full((ny, nx), np.nan)
        for k, (r, o) in enumerate(zip(sweep.rows, ok, strict=True)):
            i, j = divmod(k, ny)  # the last axis varies fastest
            if o and r.tau_a_bound is not None and r.tau_a_bound > 0:
                z[j, i] = math.log10(r.tau_a_bound)
        gx, gy = np.array(axes[0].values), np.array(axes[1].values)
        mesh = ax.pcolormesh(gx, gy, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=f"log10 certified tau_a bound{tu}")
        nan = np.isnan(z)
        if nan.any():
            ax.pcolor(gx, gy, np.ma.masked_where(~nan, np.ones_like(z)), shading="nearest", cmap="Greys",
                      vmin=0, vmax=3, hatch="xx", alpha=0.6)
            ax.plot([], [], "s", color="#bbbbbb", label="not certified")
        if axes[0].name in box and axes[1].name in box:
            (x0, x1), (y0, y1) = box[axes[0].name], box[axes[1].name]
            ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="#f0c419", lw=2, label="declared range")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right")
        ax.set_xlabel(label(axes[0].name))
        ax.set_ylabel(label(axes[1].name))
    ax.set_title(f"{sweep.spec_name}: the certificate of each point")
    out = []
    for ext in ("png", "svg"):
        path = stem.with_suffix(f".{ext}")
        fig.savefig(path, dpi=150 if ext == "png" else None, metadata={"Date": None} if ext == "svg" else None)
        out.append(path)
    plt.close(fig)
    return out


__all__ = ["write_figure"]
