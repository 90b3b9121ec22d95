"""Switching signals with an average dwell-time (ADT): generation, the hybrid timer, and the ADT check.

A switching signal is a non-decreasing list of switch times t_1 <= t_2 <= ... and the modes switched to.
It has ADT tau_a with chatter bound N0 (the paper's eq. (defADT)) when

    N(t, s) <= N0 + (t - s) / tau_a        for all t > s >= 0,

N(t, s) being the number of switches in (s, t]. The supremum over windows is approached by s -> t_i^-
and t = t_k, so it suffices to check k - i + 1 <= N0 + (t_k - t_i) / tau_a for all i <= k (O(m) with a
running minimum, :func:`check_adt`). Equivalently (the hybrid model (eq:smallHybSys)), the timer
tau(0) = N0, tau' = 1/tau_a while tau < N0 (capped at N0), tau+ = tau - 1 at a switch, stays >= 0:
:func:`adt_timer` computes it, and the random generator only switches when tau >= 1.

The CSV form (``certgen check-switching``, ``certgen simulate --switching list``) has a header row
``time,mode`` and one row per switch: the time and the mode switched to. A first row at time 0 names the
initial mode and is not a switch; without it the simulation starts in the spec's first mode (its second
when the first switch goes to the first).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from certgen.errors import ExitCode, SpecError

#: relative slack of the ADT inequality (floating-point switch times such as k * tau_a sit on the boundary)
ADT_TOL = 1e-9
#: the random generator keeps this relative margin from the boundary, well above ADT_TOL
_GEN_MARGIN = 1e-7


@dataclass(frozen=True)
class SwitchingSignal:
    """Switch times (non-decreasing), the mode index after each switch, and the initial mode.

    Attributes
    ----------
    times:
        Switch times t_1 <= t_2 <= ... (t = 0 is never a switch).
    modes:
        Index of the mode active after each switch (never equal to the mode before it).
    initial:
        Index of the mode active on [0, t_1).
    tau_a, n0:
        The ADT parameters the signal was generated for (or is to be checked against).
    kind:
        ``periodic``, ``random`` or ``list``.
    """

    times: tuple[float, ...]
    modes: tuple[int, ...]
    initial: int
    tau_a: float
    n0: float
    kind: str

    def mode_at(self, t: float) -> int:
        """The mode active at time t (after the switches at times <= t)."""
        k = int(np.searchsorted(np.asarray(self.times), t, side="right"))
        return self.initial if k == 0 else self.modes[k - 1]


@dataclass(frozen=True)
class AdtCheck:
    """Outcome of :func:`check_adt`: the worst window (s, t] = (t_first^-, t_last] and its excess."""

    ok: bool
    count: int  # switches in the worst window
    start: float  # time of the first switch in the window (s -> start^-)
    end: float  # time of the last switch in the window
    allowed: float  # N0 + (end - start) / tau_a
    excess: float  # count - allowed (<= 0 when the window satisfies defADT)

    def describe(self) -> str:
        if self.count == 0:
            return "no switches: the ADT condition holds trivially"
        verdict = "satisfies" if self.ok else "VIOLATES"
        return (f"worst window (s, t] with s -> {self.start:.9g}^-, t = {self.end:.9g}: N(t, s) = {self.count} "
                f"switches, N0 + (t - s)/tau_a = {self.allowed:.9g} (excess {self.excess:+.6g}); "
                f"the signal {verdict} the ADT definition (defADT)")


def check_adt(times: list[float] | tuple[float, ...] | np.ndarray, tau_a: float, n0: float,
              tol: float = ADT_TOL) -> tuple[bool, AdtCheck]:
    """Check a list of switch times against the ADT definition N(t, s) <= N0 + (t - s)/tau_a.

    Parameters
    ----------
    times:
        Switch times, non-decreasing (repeated times are simultaneous switches).
    tau_a, n0:
        ADT and chatter bound, tau_a > 0, n0 >= 1.
    tol:
        Relative slack: a window fails only when its excess exceeds ``tol * (1 + count)``.

    Returns
    -------
    (ok, worst):
        ``ok`` whether every window satisfies (defADT); ``worst`` the window with the largest excess.

    Notes
    -----
    With switches t_1 <= ... <= t_m, the excess of the window holding t_i..t_k is
    (k - i + 1) - N0 - (t_k - t_i)/tau_a = (k + 1 - t_k/tau_a) - (i - t_i/tau_a) - N0, so a running minimum
    of i - t_i/tau_a gives the worst window ending at each t_k in one pass.
    """
    if not tau_a > 0 or not n0 >= 1:
        raise ValueError(f"need tau_a > 0 and N0 >= 1 (got tau_a = {tau_a!r}, N0 = {n0!r})")
    ts = np.asarray(times, dtype=float)
    if ts.size and np.any(np.diff(ts) < 0):
        raise ValueError("switch times must be non-decreasing")
    if ts.size == 0:
        return True, AdtCheck(True, 0, 0.0, 0.0, n0, -n0)
    best = (-math.inf, 0, 0)
    low, low_i = math.inf, 0
    for k, tk in enumerate(ts):
        key = k - tk / tau_a
        if key < low:
            low, low_i = key, k
        excess = (k + 1 - tk / tau_a) - low - n0
        if excess > best[0]:
            best = (excess, low_i, k)
    excess, i, k = best
    count = k - i + 1
    allowed = n0 + (ts[k] - ts[i]) / tau_a
    ok = bool(count - allowed <= tol * (1 + count))
    return ok, AdtCheck(ok, count, float(ts[i]), float(ts[k]), float(allowed), float(count - allowed))


def adt_timer(times: tuple[float, ...] | list[float], tau_a: float, n0: float, t: np.ndarray) -> np.ndarray:
    """The timer tau of the hybrid ADT model at the times ``t`` (right-continuous: after switches at t).

    tau(0) = N0, tau' = 1/tau_a capped at N0, tau+ = tau - 1 at each switch (eq. (eq:smallHybSys)).
    """
    out = np.empty(len(t))
    tau, last, k = n0, 0.0, 0
    ts = list(times)
    for idx in np.argsort(t, kind="stable"):
        ti = float(t[idx])
        while k < len(ts) and ts[k] <= ti:
            tau = min(n0, tau + (ts[k] - last) / tau_a) - 1.0
            last = ts[k]
            k += 1
        out[idx] = min(n0, tau + (ti - last) / tau_a)
    return out


def timer_before_switches(sig: SwitchingSignal) -> list[float]:
    """tau(t_k^-) at each switch: >= 1 for every k exactly when the signal satisfies (defADT)."""
    out, tau, last = [], sig.n0, 0.0
    for tk in sig.times:
        tau = min(sig.n0, tau + (tk - last) / sig.tau_a)
        out.append(tau)
        tau -= 1.0
        last = tk
    return out


def _next_mode(p: int, n_modes: int, rng: np.random.Generator | None) -> int:
    if rng is None:
        return (p + 1) % n_modes
    q = int(rng.integers(n_modes - 1))
    return q if q < p else q + 1


def periodic_signal(n_modes: int, tau_a: float, n0: float, t_final: float, initial: int = 0) -> SwitchingSignal:
    """Switch every tau_a (at tau_a, 2 tau_a, ... < t_final), cycling through the modes.

    Every window of length L holds at most floor(L/tau_a) + 1 <= 1 + L/tau_a switches: (defADT) with
    N0 = 1, on its boundary (the slowest signal that is still at the ADT limit).
    """
    _check_params(n_modes, tau_a, n0)
    times, modes, p = [], [], initial
    k = 1
    while n_modes > 1 and k * tau_a < t_final:
        p = _next_mode(p, n_modes, None)
        times.append(k * tau_a)
        modes.append(p)
        k += 1
    return SwitchingSignal(tuple(times), tuple(modes), initial, tau_a, n0, "periodic")


def random_signal(n_modes: int, tau_a: float, n0: float, t_final: float, seed: int = 0,
                  initial: int = 0, mean_gap: float | None = None) -> SwitchingSignal:
    """A random switching signal that satisfies (defADT) by construction.

    Candidate gaps are exponential with mean ``mean_gap`` (default tau_a); a switch is delayed until the
    hybrid timer has reached 1 (plus a relative margin of 1e-7), so tau stays in [0, N0] and bursts of up
    to floor(N0) switches happen when N0 > 1. The next mode is uniform among the other modes.
    """
    _check_params(n_modes, tau_a, n0)
    rng = np.random.default_rng(seed)
    mean = tau_a if mean_gap is None else mean_gap
    times: list[float] = []
    modes: list[int] = []
    t, tau, p = 0.0, n0, initial
    while n_modes > 1:
        wait = max(0.0, (1.0 - tau) * tau_a) + _GEN_MARGIN * tau_a
        gap = max(float(rng.exponential(mean)), wait)
        if t + gap >= t_final:
            break
        t += gap
        tau = min(n0, tau + gap / tau_a) - 1.0
        p = _next_mode(p, n_modes, rng)
        times.append(t)
        modes.append(p)
    return SwitchingSignal(tuple(times), tuple(modes), initial, tau_a, n0, "random")


def _check_params(n_modes: int, tau_a: float, n0: float) -> None:
    if n_modes < 1:
        raise ValueError("need at least one mode")
    if not (math.isfinite(tau_a) and tau_a > 0):
        raise ValueError(f"tau_a must be a positive number (got {tau_a!r})")
    if not (math.isfinite(n0) and n0 >= 1):
        raise ValueError(f"N0 must be >= 1 (got {n0!r})")


@dataclass(frozen=True)
class SwitchLog:
    """A parsed ``time,mode`` CSV: switch times and mode labels, and the initial mode label if given."""

    times: tuple[float, ...]
    modes: tuple[str, ...]
    initial: str | None
    file: str


def read_switch_csv(path: str | Path) -> SwitchLog:
    """Parse a ``time,mode`` switching log (module docstring); SpecError names the row on malformed input."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError("", f"cannot read the switching log: {exc}", file) from exc
    rows = list(csv.reader(text.splitlines()))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows or [c.strip().lower() for c in rows[0]] != ["time", "mode"]:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise SpecError("header", f"expected the header row 'time,mode'; got {got!r}", file, 1)
    times: list[float] = []
    modes: list[str] = []
    initial: str | None = None
    current: str | None = None
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != 2:
            raise SpecError(f"row {i}", f"expected 2 columns (time,mode); got {len(row)}", file, i)
        raw_t, mode = row[0].strip(), row[1].strip()
        try:
            t = float(raw_t)
        except ValueError:
            raise SpecError(f"row {i}", f"time must be a number; got {raw_t!r}", file, i) from None
        if not math.isfinite(t) or t < 0:
            raise SpecError(f"row {i}", f"time must be finite and >= 0; got {raw_t!r}", file, i)
        if not mode:
            raise SpecError(f"row {i}", "mode is empty", file, i)
        if times and t < times[-1]:
            raise SpecError(f"row {i}", f"times must be non-decreasing; {t!r} < {times[-1]!r}", file, i)
        if mode == current:
            raise SpecError(f"row {i}", f"mode {mode!r} is already active (a switch changes the mode)", file, i)
        if t == 0 and not times and initial is None:
            initial = current = mode
            continue
        times.append(t)
        modes.append(mode)
        current = mode
    return SwitchLog(tuple(times), tuple(modes), initial, file)


def signal_from_log(log: SwitchLog, mode_names: list[str], tau_a: float, n0: float,
                    t_final: float) -> SwitchingSignal:
    """Map a parsed log onto the spec's modes (by name, or by 0-based index); switches >= t_final dropped."""

    def index(label: str, where: str) -> int:
        if label in mode_names:
            return mode_names.index(label)
        if label.isdigit() and int(label) < len(mode_names):
            return int(label)
        raise SpecError(where, f"unknown mode {label!r}; expected one of {mode_names} or an index "
                        f"0..{len(mode_names) - 1}", log.file)

    if log.initial is not None:
        initial = index(log.initial, "row 2")
    else:  # no time-0 row: start in the first mode, or the second when the first switch goes to the first
        initial = 1 if log.modes and index(log.modes[0], "switch 1") == 0 and len(mode_names) > 1 else 0
    times, modes, p = [], [], initial
    for k, (t, label) in enumerate(zip(log.times, log.modes, strict=True)):
        q = index(label, f"switch {k + 1}")
        if q == p:
            raise SpecError(f"switch {k + 1}", f"mode {label!r} is already active at t = {t!r}", log.file)
        if t >= t_final:
            break
        times.append(t)
        modes.append(q)
        p = q
    return SwitchingSignal(tuple(times), tuple(modes), initial, tau_a, n0, "list")




def run_check_switching(log: Path, tau_a: float, n0: float) -> tuple[ExitCode, str]:
    """``certgen check-switching``: (exit code, message); 0 ADT holds, 1 it fails, 2 malformed input."""
    if not (math.isfinite(tau_a) and tau_a > 0) or not (math.isfinite(n0) and n0 >= 1):
        return ExitCode.SPEC, f"bad input: need --tau-a > 0 and --n0 >= 1 (got {tau_a!r}, {n0!r})"
    try:
        parsed = read_switch_csv(log)
    except SpecError as exc:
        return ExitCode.SPEC, f"bad input: {exc.render()}"
    ok, worst = check_adt(parsed.times, tau_a, n0)
    head = f"{log}: {len(parsed.times)} switches, tau_a = {tau_a:g}, N0 = {n0:g}"
    return (ExitCode.OK if ok else ExitCode.NOT_CERTIFIED), f"{head}\n{worst.describe()}"


__all__ = ["ADT_TOL", "AdtCheck", "SwitchLog", "SwitchingSignal", "adt_timer", "check_adt", "periodic_signal",
           "random_signal", "read_switch_csv", "run_check_switching", "signal_from_log", "timer_before_switches"]
