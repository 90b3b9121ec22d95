"""Terminal summary of a certificate (rich)."""

from __future__ import annotations

import os
import sys
from typing import Any

from certgen.certificate import Certificate, DwellBrackets, Sampling, common_kind, rounding_level
from certgen.numeric import fmt_down, fmt_up


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.6g}"


def _up(v: float | None) -> str:
    """A certified upper threshold (a dwell or ADT bound) to 6 digits, rounded up; "-" for none."""
    return "-" if v is None else fmt_up(v, 6)


def _down(v: float | None) -> str:
    """A certified lower bound (a decay rate) to 6 digits, rounded down; "-" for none."""
    return "-" if v is None else fmt_down(v, 6)


def _cell(key: str, v: float | None) -> str:
    """A table cell in its key's direction, as the reports print it (certgen.report.view.directed)."""
    from certgen.report.view import Down, Up, directed

    d = directed(key, v)
    return _up(d) if isinstance(d, Up) else _down(d) if isinstance(d, Down) else _f(v)


def _table(con: Any, title: str, keys: list[tuple[str, str]], rows: list[tuple[str, dict[str, float | None]]],
           directed: bool = True) -> None:
    """A table of numbers that never cuts one: one column per key when the terminal is wide enough, else one
    column per row (transposed), else one key-value block per row. ``keys`` pairs a field with its header;
    ``directed`` rounds certified numbers in their keys' directions (not for design coefficients such as the
    filters', whose gamma_o is not an ISS gain)."""
    from rich.table import Table

    if not rows:  # a not-certified analysis may have no certified mode to tabulate
        return
    cells = {name: {k: _cell(k, vals.get(k)) if directed else _f(vals.get(k)) for k, _ in keys} for name, vals in rows}
    # rich draws a column as its widest cell plus 3 (padding and the rule)
    wide = sum(max(len(h), *(len(cells[n][k]) for n, _ in rows)) + 3 for k, h in keys) + \
        max(4, *(len(n) for n, _ in rows)) + 4
    tall = max(len(h) for _, h in keys) + 4 + sum(max(len(n), *(len(cells[n][k]) for k, _ in keys)) + 3
                                                 for n, _ in rows)
    if wide <= con.width:
        t = Table(title=title)
        t.add_column("mode", no_wrap=True)
        for _, h in keys:
            t.add_column(h, justify="right", no_wrap=True)
        for n, _ in rows:
            t.add_row(n, *(cells[n][k] for k, _ in keys))
        con.print(t)
    elif tall <= con.width:
        t = Table(title=title)
        t.add_column("", no_wrap=True)
        for n, _ in rows:
            t.add_column(n, justify="right", no_wrap=True)
        for k, h in keys:
            t.add_row(h, *(cells[n][k] for n, _ in rows))
        con.print(t)
    else:
        con.print(title)
        for n, _ in rows:
            con.print(f"  {n}:")
            for k, h in keys:
                con.print(f"    {h} = {cells[n][k]}")


def _kind(d: DwellBrackets) -> str:
    """The common Lyapunov function's kind, from the stored blocks' lift degrees."""
    return common_kind((b.degree for b in d.mdt_blocks), short=True)


def _front_line(s: Sampling) -> str:
    """One line for ``--front``: per bound factor the bound (one mode: the rate) and the mean inter-event times
    as fractions of h*."""
    f = s.front
    assert f is not None
    if not f.points:
        return f"front: {f.note}"
    one = len(s.modes) == 1
    hs = f.h_star

    def frac(v: float | None) -> str:
        return "-" if v is None or not hs else f"{v / hs:.2g}"

    parts = []
    for p in f.points:
        c = p.communication
        x = (("no rate" if p.rate is None else f"rate {_down(p.rate)}") if one else
             "no bound" if p.tau_a_bound is None else f"{fmt_up(p.tau_a_bound, 3)} s")
        why = p.verdict if p.verdict != "certified" else "scenario failed"
        parts.append(f"F {p.factor:g}: {x}, " + (f"{frac(c.output_mean)} / {frac(c.input_mean)}" if c else why))
    what = "certified decay rate" if one else "certified bound"
    of = f"h* = {_f(hs)} s" if hs else "h* (not known here)"
    return (f"front ({what}; mean output / input inter-event time as a fraction of {of}, standard scenario): "
            + "; ".join(parts))


def print_summary(cert: Certificate) -> None:
    """Verdict, bound, per-mode constants, sampling rule and failed checks, as rich tables."""
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:
            # the reader closed the pipe (`certgen analyze X | head -1`): stop printing but keep the command's
            # exit code; rich's default exits 1, which is the not-certified code
            self.quiet = True
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())

    con = _Console(highlight=False, soft_wrap=True)
    colour = "green" if cert.verdict == "certified" else "red"
    scope = " [bold yellow](REGIONAL: on the declared region only)[/bold yellow]" if cert.regional else ""
    con.print(f"[bold]{cert.spec.name}[/bold] ({cert.kind}): [bold {colour}]{cert.verdict}[/bold {colour}]{scope}")
    if cert.sampling is not None and cert.sampling.default_rule is not None:
        from certgen.report.rule import default_rule_text

        # first the answer to "what do I build?": the rule to implement and its own bound
        con.print(f"[bold]rule to implement (default):[/bold] {default_rule_text(cert.sampling.default_rule)}")
    unit = f" {cert.time_unit}" if cert.time_unit else ""
    bound = "none" if cert.tau_a_bound is None else f"tau_a > {fmt_up(cert.tau_a_bound, 6)}{unit}"
    prop = "" if cert.tau_a is None else (
        f"   proposed tau_a = {cert.tau_a:.6g} ("
        + ("certified" if cert.tau_a_bound is not None and cert.tau_a > cert.tau_a_bound else "not certified") + ")")
    # a sampled certificate carries two rules: say which one the headline bound belongs to
    whose = (" of the event rule" if cert.sampling is not None else
             " of the V_p below" if cert.dwell is not None and cert.dwell.common and cert.tau_a_bound else "")
    con.print(f"certified ADT bound{whose}: {bound}{prop}   ({cert.theorem})")
    if cert.chi_bar is not None and cert.tau_a_bound and rounding_level(cert.chi_bar):
        con.print(f"  (rounding-level: chi_bar - 1 = {cert.chi_bar - 1:.2g}, so the modes nearly share one Lyapunov "
                  "function and the bound is at the scale of floating-point rounding: read it as 'switch at any "
                  "rate')")
    if cert.sampling is not None and cert.sampling.mdt is not None and cert.sampling.mdt.T == 0 and cert.tau_a_bound:
        where = ("" if cert.sampling.mdt.level is None else
                 f" from {{S <= {fmt_down(cert.sampling.mdt.level, 6)}}} inside the region")
        con.print(f"  (Theorem 2's bound; the same event rule keeps the loop GES{where} under every switching signal, "
                  "whatever the dwell times: one quadratic form S for every mode, sampling.mdt)")
    if cert.dwell is not None and cert.dwell.common and cert.tau_a_bound:
        con.print("  (the bound of these ISS Lyapunov functions V_p; the unforced cascade is stable under every "
                  "switching signal: see 'dwell time' below)")
    if cert.tau_a_bound_n0 is not None:
        how = (f"every switching signal: one {_kind(cert.dwell)} for every mode" if cert.dwell is not None
               and cert.dwell.common else "minimum dwell time, Geromel & Colaneri: with N0 = 1 every dwell is >= tau_a")
        con.print(f"certified for the spec's N0 = 1: tau_a > {fmt_up(cert.tau_a_bound_n0, 6)} ({how})")
    if cert.guarantee:
        con.print(f"guarantee: {cert.guarantee}")
    if cert.parameter_box:
        con.print("[bold yellow]ROBUST[/bold yellow] over the parameter box " + cert.shown_box()
                  + " (every value, constant or varying in time"
                  + ("; the observer runs the plant's model at the same value" if cert.kind != "cascade" else "")
                  + "); nominal values " + cert.shown_parameters())
    elif cert.parameters:
        con.print("parameters (the certificate holds at these values only, not over a declared range): "
                  + cert.shown_parameters())
    for flag in cert.flags:
        con.print(f"[bold yellow]flag:[/bold yellow] {flag}")
    if cert.region is not None:
        con.print(f"[yellow]{cert.region.statement}[/yellow]")
    for r in cert.reasons:
        con.print(f"  [red]reason:[/red] {r}")
    mode_keys = ["a_o", "gamma_o", "a_c", "gamma_c", "nu_bar", "weight", "a_p", "gamma_p"]
    # gamma_o, gamma_c here are ISS gains; the filters' gains below are printed as gammaf_o, gammaf_c
    _table(con, "modes (ISS constants)", [(k, k) for k in mode_keys],
           [(m.name, {k: getattr(m, k) for k in mode_keys}) for m in cert.modes])
    if cert.chi_bar is not None:
        pair = "->".join(cert.chi_pair) if cert.chi_pair else "-"
        # jump gains are upper bounds (rounded up), the rate a lower bound (rounded down), as the card prints them
        con.print(f"chi_bar = {_up(cert.chi_bar)} (exact {_up(cert.chi_exact)}, eq. defchibar "
                  f"{_up(cert.chi_defchibar)}; set by switch {pair});  a = {_down(cert.a)} (set by mode "
                  f"'{cert.a_mode}')")
    if cert.dwell is not None and cert.dwell.common:
        con.print(f"dwell time: every switching signal (MDT = ADT = 0 for every N0; one {_kind(cert.dwell)} "
                  "for every mode of the unforced cascade, so no destabilising signal exists"
                  + (", REGIONAL: from {z'Pz <= 1} inside the box)" if cert.dwell.common_level is not None else ")"))
        # a rate of V = z'Pz of degree 2k is 2k times the rate of the bound it gives on the block's state
        con.print("  " + "; ".join(
            f"states {b.states[0]}-{b.states[1] - 1}: "
            + ("quadratic" if b.degree == 1 else f"degree {2 * b.degree} (JSON degree {b.degree}: the lift)")
            + (f", V decreases at rate {fmt_down(b.rate)}, the bound on the state at "
               f"{fmt_down(b.rate / (2 * b.degree))}"
               if b.rate is not None else "") for b in cert.dwell.mdt_blocks))
    elif cert.dwell is not None:
        d = cert.dwell
        # the lower ends of the brackets (destabilising dwells) rounded down, as the reports print them
        low = [f"MDT {_down(d.mdt_lower.bound)} (N0 = 1)"] if d.mdt_lower is not None else []
        # the ADT witnesses (--full adds one per N0), each signal and bound once, with the N0s it is the best for
        same: dict[tuple[float, ...], list[float]] = {}
        for w in (d.adt_lower, *d.adt_lower_n0):
            if w is not None and w.n0 not in same.setdefault((w.bound, *w.dwells), []):
                same[(w.bound, *w.dwells)].append(w.n0)
        low += [f"ADT {_down(key[0])} (N0 = {', '.join(f'{k:g}' for k in n0s)}"
                + (": the same signal" if len(n0s) > 1 else "") + ")" for key, n0s in same.items()]
        # certified thresholds are printed rounded up (a number printed below the proved one would be a false claim)
        con.print(f"dwell time: certified MDT {_up(d.mdt)} (Geromel & Colaneri, every dwell >= it), ADT {_up(d.adt)} "
                  f"(every N0, unforced cascade); destabilising periodic signals found at "
                  f"{', '.join(low) if low else 'none'}")
    if cert.mode_dependent_adt:
        box = " for every parameter value in the box, constant or varying in time" if cert.parameter_box else ""
        con.print(f"mode-dependent ADT (unforced cascade{box}, N_p(s, t) <= N0 + T_p(s, t) / tau_p, switches out "
                  "of p): " + ", ".join(f"tau_{k} > {_up(v)}" for k, v in cert.mode_dependent_adt.items()))
    if cert.constant_parameters is not None:
        cp = cert.constant_parameters
        con.print(f"for constant parameters ({', '.join(cp.parameters)}; V_p depending on them, unforced system on "
                  f"{cp.states}): tau_a > {fmt_up(cp.tau_a_bound, 6)} (a = {_down(cp.a)}, chi = {_up(cp.chi)}; "
                  "docs/derivations.md §11)")
        ws = [w for w in (cp.mdt_lower, cp.adt_lower) if w is not None]
        con.print("  lower end (destabilising periodic signals at the box's corners and centre): "
                  + ("; ".join(f"{'MDT' if w.n0 == 1 else 'ADT'} {_down(w.bound)} (N0 = {w.n0:g}) at "
                               + ", ".join(f"{k} = {v:g}" for k, v in w.at.items()) for w in ws)
                     if ws else "none found"))
    if cert.sampling is not None and cert.sampling.mdt is not None and cert.sampling.mdt.T == 0:
        lvl = cert.sampling.mdt.level
        con.print(f"event rule, every switching signal: one quadratic form S = v'Xv + eta_o + eta_c for every mode "
                  f"decreases at rate {_down(cert.sampling.mdt.rate)} and a switch keeps it, so the loop is GES "
                  "whatever the dwell times (minimum dwell time 0; docs/derivations.md §8)"
                  + ("" if lvl is None else f"; REGIONAL: from {{S <= {fmt_down(lvl, 6)}}}, whose states and sampling "
                     "errors lie in the declared box"))
    elif cert.sampling is not None and cert.sampling.mdt is not None:
        con.print(f"event rule, minimum dwell time: every switching signal whose dwells are all >= "
                  f"{fmt_up(cert.sampling.mdt.T, 6)} keeps the loop GES (clock-dependent V, decay rate "
                  f"{_down(cert.sampling.mdt.rate)}; with N0 = 1 an ADT claim; docs/derivations.md §8)")
    if cert.sampling is not None:
        s = cert.sampling
        filt = ["beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c"]
        _table(con, f"sampling rule (lambda = {s.lambda_:g}, c0 = {_down(s.c0)}, zeta* = {_up(s.zeta_star)})",
               [(k, k.replace("gamma", "gammaf")) for k in filt],
               [(sm.name, {k: getattr(sm, k) for k in filt}) for sm in s.modes], directed=False)
        con.print(s.event_rule)
        from certgen.report.rule import event_design_text

        design = event_design_text(s, cert.tau_a_bound)
        if design:
            con.print(design)
        if s.periodic is not None:
            from certgen.report.rule import periodic_text

            con.print(periodic_text(s.periodic))
        from certgen.report.rule import fixed_rate_text

        con.print(fixed_rate_text(s.rules, s.rules_note, s.periodic.h_star if s.periodic else None))
        if s.front is not None:
            con.print(_front_line(s))
    failed = [c for c in cert.checks if c.status == "failed"]
    counts = {k: sum(c.status == k for c in cert.checks) for k in ("proved", "passed", "failed")}
    con.print(f"checks: {counts['proved']} proved, {counts['passed']} passed, {counts['failed']} failed")
    for c in failed:
        con.print(f"  [red]failed[/red] [{c.method}] {c.mode}: {c.name}: margin {_f(c.worst_margin)}"
                  + (f" witness {c.witness}" if c.witness else ""))
    for what in cert.skipped:
        con.print(f"[dim]not computed in this run: {what}[/dim]")
