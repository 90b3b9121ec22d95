"""The figure of the event rule's front (``analyze --front``): what the rule sends against the certified bound.

Both axes are logarithmic: x the certified ADT bound (for one mode, the certified decay rate), y the standard
scenario's mean inter-event time per channel as a fraction of h*, with h* drawn at 1 (the periodic sampling limit)
and the certificate's own factor marked. SVG for the Markdown report, PDF for the LaTeX one, with fixed metadata
and element ids so that the same front gives the same bytes.
"""

from __future__ import annotations

from pathlib import Path

from certgen.certificate import Certificate
from certgen.numeric import fmt_down


def write_front_figure(cert: Certificate, stem: Path) -> list[Path]:
    """``<stem>.svg`` and ``<stem>.pdf`` of ``cert.sampling.front``; the files written (none without points that
    carry communication and an h*)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    s = cert.sampling
    front = s.front if s is not None else None
    if s is None or front is None or not front.h_star:
        return []
    hs = front.h_star
    one_mode = len(s.modes) == 1
    ok = [p for p in front.points if p.communication is not None and p.communication.output_mean is not None
          and p.communication.input_mean is not None and (p.rate if one_mode else p.tau_a_bound)]
    if not ok:
        return []
    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xs = [float((p.rate if one_mode else p.tau_a_bound) or 0.0) for p in ok]
    for attr, label, marker in (("output_mean", "output channel", "o"), ("input_mean", "input channel", "s")):
        ys = [float(getattr(p.communication, attr)) / hs for p in ok]
        ax.plot(xs, ys, marker=marker, label=label)
    own = s.thresholds.factor if s.thresholds is not None else None
    for p, x in zip(ok, xs, strict=True):
        c = p.communication
        assert c is not None and c.output_mean is not None
        ax.annotate(f"F={p.factor:g}", (x, c.output_mean / hs), textcoords="offset points", xytext=(4, 4),
                    fontsize=7)
        if p.factor == own:
            ax.axvline(x, color="grey", linestyle=":", label=f"this certificate (F = {own:g})")
    # beside it, what has a guaranteed minimum inter-event time (with the comparisons): the certified periodic
    # samplers (mean = minimum = h) and the recommended fixed-rate rule (its scenario mean; minimum h)
    per = [((pp.decay_rate if one_mode else pp.tau_a_bound), pp.h / hs) for pp in (s.periodic.certified if s.periodic
                                                                                  else [])]
    per = [(x, y) for x, y in per if x > 0]
    if per:
        ax.plot([x for x, _ in per], [y for _, y in per], "^--", color="tab:green", ms=5,
                label="periodic sampling, certified (guaranteed minimum = h)")
    for r in s.rules[:1]:
        x = r.decay_rate if one_mode else r.tau_a_bound
        c = r.communication
        if x > 0 and c is not None and c.output_mean is not None:
            ax.plot([x], [c.output_mean / hs], "D", color="tab:red", ms=6,
                    label=f"{'requested' if r.requested else 'recommended'} {r.kind.replace('_', '-')} rule, output "
                    f"(guaranteed minimum h = {fmt_down(r.h, 3)} s)")
    ax.axhline(1.0, color="black", linewidth=0.8, label=f"h* = {hs:.4g} s (periodic sampling limit)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import LogFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(LogFormatter(labelOnlyBase=False))
        axis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
    unit = f" [{cert.time_unit}]" if cert.time_unit else " [s]"
    ax.set_xlabel("certified decay rate [1/s]" if one_mode else f"certified ADT bound tau_a{unit}")
    ax.set_ylabel("mean inter-event time / h*")
    ax.set_title(f"{cert.spec.name}: the event rule's front (standard scenario)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    with matplotlib.rc_context({"svg.hashsalt": "certgen"}):
        for ext, meta in (("svg", {"Date": None}), ("pdf", {"CreationDate": None, "ModDate": None})):
            path = stem.with_suffix(f".{ext}")
            fig.savefig(path, format=ext, metadata=meta)
            out.append(path)
    return out
