"""Emit a certified sampling rule as small, dependency-free Python and C sources: a fixed-rate rule (periodic
or PETC, below) or a time-regularised rule (:func:`tr_python`, :func:`tr_c`, at the end of the module).

The rule is examined only at the ticks ``k h`` of one global clock. Per active mode, at a tick:

* sensor: send ``y`` (then ``y_d := y``) iff ``sum_j (y_j - y_d_j)^2 > sigma_o^2 sum_j y_j^2``;
* controller: send ``z`` (then ``z_d := z``; the actuator applies ``u = k(z_d)``) iff
  ``sum_j (z_j - z_d_j)^2 > sigma_c^2 sum_j z_j^2``;

and at a switch of mode (at any time) both channels are sent and the tick clock keeps running.

Python and C take the same decision bit for bit: ``s2 = sigma * sigma`` is computed here and written with
``repr`` into both sources (C never squares sigma), both accumulate ``e2`` (squared differences) and ``v2``
(squares) left to right in a plain loop, and both compare ``e2 > s2 * v2``. The C side must be compiled with
IEEE double arithmetic (``FLT_EVAL_METHOD == 0``, e.g. SSE2) and without contraction into fused multiply-adds
(``-ffp-contract=off``).
"""

from __future__ import annotations

import math
import textwrap

from certgen.certificate import Certificate, FixedRateRule
from certgen.report.emit import box_statement


def _s2(rule: FixedRateRule) -> list[tuple[float, float]]:
    """The squared thresholds per mode, after checking that the rule can be written out faithfully."""
    if not (math.isfinite(rule.h) and rule.h > 0):
        raise ValueError(f"tick period h must be positive and finite, got {rule.h!r}")
    if not rule.modes:
        raise ValueError("the rule has no modes")
    names = [m.name for m in rule.modes]
    if len(set(names)) != len(names):
        raise ValueError(f"mode names must be unique, got {names!r}")
    out = []
    for m in rule.modes:
        for label, sigma in (("sigma_o", m.sigma_o), ("sigma_c", m.sigma_c)):
            if not (math.isfinite(sigma) and sigma >= 0):
                raise ValueError(f"mode {m.name!r}: {label} must be finite and >= 0, got {sigma!r}")
            if not math.isfinite(sigma * sigma):
                raise ValueError(f"mode {m.name!r}: {label}^2 overflows, got {sigma!r}")
        out.append((m.sigma_o * m.sigma_o, m.sigma_c * m.sigma_c))
    return out


def _fixed_rate_s2(cert: Certificate, rule: FixedRateRule) -> list[tuple[float, float]]:
    """The squared thresholds of a periodic or PETC rule of ``cert``, after the checks both emitters need."""
    if rule.kind == "time_regularised":
        raise ValueError("a time-regularised rule is emitted by tr_python / tr_c")
    s2 = _s2(rule)
    _check_rule_of(cert, rule)
    return s2


def _check_rule_of(cert: Certificate, rule: FixedRateRule) -> None:
    sampling = cert.sampling
    if sampling is not None and rule not in sampling.rules:
        raise ValueError("the rule is not one of the certificate's fixed-rate rules (cert.sampling.rules)")


def _coverage(cert: Certificate, rule: FixedRateRule) -> str:
    if cert.verdict != "certified":
        return (f"NOT COVERED: the verdict is {cert.verdict!r}, so the certificate guarantees nothing for this "
                "rule.")
    if rule.kind == "time_regularised":
        return (f"The certificate covers exactly this rule with waiting time T = {rule.h!r} s: each channel has "
                "its own timer, restarted at its transmissions and at switches; once the timer has reached T the "
                "strict '>' test below is monitored CONTINUOUSLY and the channel sends as soon as it holds (at the "
                "crossing). Evaluating step() at a finite rate delays transmissions by up to that period: that "
                "implementation is NOT covered by this certificate (for a fixed-rate loop certify a periodic or "
                "petc rule with certgen analyze --rule). Other waiting times or thresholds are not covered either.")
    return (f"The certificate covers exactly this rule on a fixed-rate loop at period h = {rule.h!r} s: both "
            "channels are examined only at the ticks k h of ONE global clock, with the strict '>' tests below, "
            "and a switch of mode forces both transmissions (y_d := y, z_d := z) without restarting the clock. "
            "Any other implementation (another period, continuous monitoring, a clock restarted at switches, "
            "'>=' instead of '>', different thresholds) is not covered.")


#: per kind: the title, the period's name, and the rule in words (the rest of the header is shared)
_RULE_TEXT = {
    "fixed-rate": ("Fixed-rate sampling rule ({kind})", "Tick period h", [
        "At every tick k h, in the active mode:",
        "  sensor:     send y (y_d := y)               iff sum_j (y_j - y_d_j)^2 > sigma_o^2 sum_j y_j^2",
        "  controller: send z (z_d := z, u = k(z_d))   iff sum_j (z_j - z_d_j)^2 > sigma_c^2 sum_j z_j^2",
        "At a switch of mode (any time, not only at a tick): send both channels (y_d := y, z_d := z) and change",
        "the mode; the tick clock is NOT restarted. sigma = 0 sends at every tick where the value changed."]),
    "time_regularised": ("Time-regularised sampling rule", "Waiting time T", [
        "In the active mode, at time t:",
        "  sensor:     send y (y_d := y, t_o := t) iff t - t_o >= T and sum_j (y_j - y_d_j)^2 > sigma_o^2 sum_j y_j^2",
        "  controller: send z (z_d := z, t_c := t) iff t - t_c >= T and sum_j (z_j - z_d_j)^2 > sigma_c^2 sum_j z_j^2",
        "At a switch of mode: send both channels (y_d := y, z_d := z), restart both timers (t_o := t_c := t)."]),
}


def _header(cert: Certificate, rule: FixedRateRule) -> list[str]:
    """The header text shared by both sources of a rule, one entry per line (not yet escaped)."""
    title, period, words = _RULE_TEXT["time_regularised" if rule.kind == "time_regularised" else "fixed-rate"]
    # the rule's own claim: on a regional spec its level is for the rule's V, not the event rule's
    region = rule.region.statement if rule.region is not None else "Global certificate (no region declared)."
    region += box_statement(cert)
    modes = [f"  {i} = {m.name!r}: sigma_o = {m.sigma_o!r}, sigma_c = {m.sigma_c!r}" for i, m in enumerate(rule.modes)]
    return [
        f"{title.format(kind=rule.kind)} for spec {cert.spec.name!r}.",
        "",
        f"certgen {cert.certgen_version}; spec sha256 {cert.spec.sha256}.",
        f"Verdict: {cert.verdict}; rule status: {rule.status}; kind: {rule.kind}.",
        f"{period} = {rule.h!r} s. Certified for every average-dwell-time switching signal with",
        f"tau_a > {rule.tau_a_bound!r} s (any N0" + (f"; the regional initial set below is for N0 = {cert.N0:g})."
                                                    if rule.region is not None else ")."),
        f"Guaranteed minimum inter-event time of the triggered transmissions: {rule.min_inter_event!r} s.",
        *textwrap.wrap(region, 110),
        *textwrap.wrap(_coverage(cert, rule), 110),
        "",
        *words,
        "Modes (index = spec order):",
        *modes,
    ]


def _py_doc(text: str) -> str:
    """Escape a text for the inside of a triple-quoted (non-raw) Python string: it decodes back to ``text``."""
    return text.encode("unicode_escape").decode("ascii").replace('"', '\\"')


def _c_comment(text: str) -> str:
    """Make a text safe inside a C block comment (no ``*/``, ``/*``, trigraphs or line breaks)."""
    text = "".join(c if c.isprintable() else " " for c in text)
    return text.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")


def _py_prelude(header: list[str], rule: FixedRateRule, s2: list[tuple[float, float]], const: str) -> str:
    """The shared start of both Python modules: docstring, the period constant, the threshold tables, the mode
    check and the threshold test (written once, so both rules test bit for bit alike)."""
    doc = "\n".join(_py_doc(line) for line in header)
    modes = "\n".join(f"    {m.name!r}: ({o!r}, {c!r}),  # {i}"
                      for i, (m, (o, c)) in enumerate(zip(rule.modes, s2, strict=True)))
    names = "".join(f"{m.name!r}, " for m in rule.modes)
    table = "".join(f"({o!r}, {c!r}), " for o, c in s2)
    return f'''"""{doc}
"""

from collections.abc import Sequence

{const} = {rule.h!r}

#: mode name -> (sigma_o^2, sigma_c^2), written with repr (exact)
MODES = {{
{modes}
}}

#: mode names by index (spec order)
NAMES = ({names})

_S2 = ({table})


def _mode(mode: int) -> int:
    if not 0 <= mode < len(_S2):
        raise ValueError(f"mode index must be in 0..{{len(_S2) - 1}}, got {{mode!r}}")
    return mode


def _exceeds(v: Sequence[float], v_d: Sequence[float], s2: float) -> bool:
    """sum (v - v_d)^2 > s2 sum v^2, accumulated left to right (the C source does the same)."""
    if len(v) != len(v_d):
        raise ValueError(f"value and held value differ in length: {{len(v)}} != {{len(v_d)}}")
    e2 = 0.0
    v2 = 0.0
    for i in range(len(v)):
        a = float(v[i])
        d = a - float(v_d[i])
        e2 += d * d
        v2 += a * a
    return e2 > s2 * v2
'''


def petc_python(cert: Certificate, rule: FixedRateRule) -> str:
    """A dependency-free Python module implementing the fixed-rate rule.

    Parameters
    ----------
    cert : Certificate
        The certificate the rule belongs to (spec, version, verdict and region go into the header).
    rule : FixedRateRule
        The certified rule: tick period, per-mode thresholds and bounds.

    Returns
    -------
    str
        Module text defining ``H``, ``MODES`` (name -> ``(s2_o, s2_c)``), ``NAMES``, ``sensor_send``,
        ``controller_send`` and the class ``FixedRateRule`` (``tick`` and ``switch``).

    Raises
    ------
    ValueError
        If the rule has a non-positive period, a negative or non-finite threshold, duplicate mode names, or
        is not one of ``cert.sampling.rules``.
    """
    s2 = _fixed_rate_s2(cert, rule)
    return _py_prelude(_header(cert, rule), rule, s2, "#: tick period (s) of the one global clock\nH") + '''

def sensor_send(mode: int, y: Sequence[float], y_d: Sequence[float]) -> bool:
    """At a tick in mode index ``mode``: must the output y be sent?"""
    return _exceeds(y, y_d, _S2[_mode(mode)][0])


def controller_send(mode: int, z: Sequence[float], z_d: Sequence[float]) -> bool:
    """At a tick in mode index ``mode``: must the controller output z be sent (actuator applies u = k(z_d))?"""
    return _exceeds(z, z_d, _S2[_mode(mode)][1])


class FixedRateRule:
    """Active mode and held values; call ``tick`` every H seconds and ``switch`` at each switch of mode."""

    def __init__(self, mode: int, y_d: Sequence[float], z_d: Sequence[float]) -> None:
        self.mode = _mode(mode)
        self.y_d = [float(c) for c in y_d]
        self.z_d = [float(c) for c in z_d]

    def tick(self, y: Sequence[float], z: Sequence[float]) -> tuple[bool, bool]:
        """Evaluate both channels at a tick; returns (sent_o, sent_c) and updates the held values."""
        sent_o = sensor_send(self.mode, y, self.y_d)
        sent_c = controller_send(self.mode, z, self.z_d)
        if sent_o:
            self.y_d = [float(c) for c in y]
        if sent_c:
            self.z_d = [float(c) for c in z]
        return sent_o, sent_c

    def switch(self, mode: int, y: Sequence[float], z: Sequence[float]) -> None:
        """Switch of mode (at any time): both channels are sent; the tick clock keeps running."""
        self.mode = _mode(mode)
        self.y_d = [float(c) for c in y]
        self.z_d = [float(c) for c in z]
'''


def _c_prelude(header_lines: list[str], rule: FixedRateRule, s2: list[tuple[float, float]], const: str) -> str:
    """The shared start of both C units: header comment, the period constant, the threshold table and the
    threshold test (written once, so both rules test bit for bit alike)."""
    header = "\n".join((" * " + _c_comment(line)).rstrip() for line in header_lines)
    n = len(rule.modes)
    table = ",\n".join(f"    {{{o!r}, {c!r}}}  /* {i} = {_c_comment(repr(m.name))} */"
                       for i, (m, (o, c)) in enumerate(zip(rule.modes, s2, strict=True)))
    return f"""/*
{header}
 *
 * Bit-for-bit agreement with the Python module needs IEEE double arithmetic (FLT_EVAL_METHOD == 0) and no
 * fused multiply-add: compile with -ffp-contract=off (GCC, Clang) or the equivalent.
 */
#include <stddef.h>

{const} = {rule.h!r};

#define CERTGEN_NMODES {n}

/* {{sigma_o^2, sigma_c^2}} per mode index (spec order), written with repr (exact) */
static const double CERTGEN_S2[CERTGEN_NMODES][2] = {{
{table}
}};

/* sum (v - v_d)^2 > s2 sum v^2, accumulated left to right (the Python module does the same) */
static int certgen_exceeds(const double *v, const double *v_d, size_t n, double s2) {{
    double e2 = 0.0, v2 = 0.0;
    size_t i;
    for (i = 0; i < n; ++i) {{
        double d = v[i] - v_d[i];
        e2 += d * d;
        v2 += v[i] * v[i];
    }}
    return e2 > s2 * v2;
}}
"""


def petc_c(cert: Certificate, rule: FixedRateRule) -> str:
    """A C99 translation unit implementing the fixed-rate rule (depends only on ``<stddef.h>``).

    Parameters
    ----------
    cert : Certificate
        The certificate the rule belongs to (spec, version, verdict and region go into the header comment).
    rule : FixedRateRule
        The certified rule: tick period, per-mode thresholds and bounds.

    Returns
    -------
    str
        C source with ``CERTGEN_H``, the table ``CERTGEN_S2`` of ``{sigma_o^2, sigma_c^2}`` per mode,
        ``certgen_sensor_send``, ``certgen_controller_send``, the struct ``certgen_rule`` and
        ``certgen_init``, ``certgen_tick``, ``certgen_switch``. Compile with ``-ffp-contract=off``.

    Raises
    ------
    ValueError
        If the rule has a non-positive period, a negative or non-finite threshold, duplicate mode names, or
        is not one of ``cert.sampling.rules``.
    """
    s2 = _fixed_rate_s2(cert, rule)
    return _c_prelude(_header(cert, rule), rule, s2,
                      "/* tick period (s) of the one global clock */\nstatic const double CERTGEN_H") + """
/* at a tick: must the output y (ny entries) be sent? A mode outside the table sends (not certified). */
static int certgen_sensor_send(int mode, const double *y, const double *y_d, size_t ny) {
    if (mode < 0 || mode >= CERTGEN_NMODES) return 1;
    return certgen_exceeds(y, y_d, ny, CERTGEN_S2[mode][0]);
}

/* at a tick: must z (nz entries) be sent (actuator applies u = k(z_d))? A mode outside the table sends. */
static int certgen_controller_send(int mode, const double *z, const double *z_d, size_t nz) {
    if (mode < 0 || mode >= CERTGEN_NMODES) return 1;
    return certgen_exceeds(z, z_d, nz, CERTGEN_S2[mode][1]);
}

/* active mode and held values; y_d (ny entries) and z_d (nz entries) point to storage owned by the caller */
typedef struct {
    int mode;
    double *y_d;
    double *z_d;
    size_t ny, nz;
} certgen_rule;

/* bind the held-value storage (already holding the initial y_d, z_d); returns -1 for a bad mode, else 0 */
static int certgen_init(certgen_rule *r, int mode, double *y_d, size_t ny, double *z_d, size_t nz) {
    if (mode < 0 || mode >= CERTGEN_NMODES) return -1;
    r->mode = mode;
    r->y_d = y_d;
    r->z_d = z_d;
    r->ny = ny;
    r->nz = nz;
    return 0;
}

/* call every CERTGEN_H seconds: bit 0 = y sent, bit 1 = z sent; the held values are updated */
static int certgen_tick(certgen_rule *r, const double *y, const double *z) {
    int out = 0;
    size_t i;
    if (certgen_sensor_send(r->mode, y, r->y_d, r->ny)) {
        for (i = 0; i < r->ny; ++i) r->y_d[i] = y[i];
        out |= 1;
    }
    if (certgen_controller_send(r->mode, z, r->z_d, r->nz)) {
        for (i = 0; i < r->nz; ++i) r->z_d[i] = z[i];
        out |= 2;
    }
    return out;
}

/* at a switch of mode (any time): both channels are sent; the tick clock is NOT restarted.
 * Returns -1 (and changes nothing) for a mode outside the table, else 0. */
static int certgen_switch(certgen_rule *r, int mode, const double *y, const double *z) {
    size_t i;
    if (mode < 0 || mode >= CERTGEN_NMODES) return -1;
    r->mode = mode;
    for (i = 0; i < r->ny; ++i) r->y_d[i] = y[i];
    for (i = 0; i < r->nz; ++i) r->z_d[i] = z[i];
    return 0;
}
"""


# --- the time-regularised rule (docs/time_regularised.md) -------------------------------------------------------


def tr_python(cert: Certificate, rule: FixedRateRule) -> str:
    """A dependency-free Python module implementing a time-regularised rule.

    Parameters
    ----------
    cert : Certificate
        The certificate the rule belongs to.
    rule : FixedRateRule
        A rule of kind ``time_regularised``.

    Returns
    -------
    str
        Module text defining ``T``, ``MODES``, ``NAMES`` and the class ``TimeRegularisedRule`` (``step``,
        ``switch``); the threshold test is the one of the fixed-rate module, bit for bit.

    Raises
    ------
    ValueError
        As :func:`petc_python`, or if the rule is not time-regularised.
    """
    if rule.kind != "time_regularised":
        raise ValueError(f"not a time-regularised rule: {rule.kind!r}")
    s2 = _s2(rule)
    _check_rule_of(cert, rule)
    return _py_prelude(_header(cert, rule), rule, s2,
                       "#: waiting time (s) after each transmission of a channel\nT") + '''

class TimeRegularisedRule:
    """Active mode, held values and the time of each channel's last transmission. Construct it when both
    channels are sent at time ``t``; call ``step`` continuously and ``switch`` at each switch of mode."""

    def __init__(self, mode: int, t: float, y: Sequence[float], z: Sequence[float]) -> None:
        self.mode = _mode(mode)
        self.y_d = [float(c) for c in y]
        self.z_d = [float(c) for c in z]
        self.t_o = self.t_c = float(t)

    def step(self, t: float, y: Sequence[float], z: Sequence[float]) -> tuple[bool, bool]:
        """Evaluate both channels at time ``t``; returns (sent_o, sent_c) and updates the held values."""
        s2_o, s2_c = _S2[self.mode]
        sent_o = t - self.t_o >= T and _exceeds(y, self.y_d, s2_o)
        sent_c = t - self.t_c >= T and _exceeds(z, self.z_d, s2_c)
        if sent_o:
            self.y_d = [float(c) for c in y]
            self.t_o = float(t)
        if sent_c:
            self.z_d = [float(c) for c in z]
            self.t_c = float(t)
        return sent_o, sent_c

    def switch(self, mode: int, t: float, y: Sequence[float], z: Sequence[float]) -> None:
        """Switch of mode at time ``t``: both channels are sent and both timers restart."""
        self.mode = _mode(mode)
        self.y_d = [float(c) for c in y]
        self.z_d = [float(c) for c in z]
        self.t_o = self.t_c = float(t)
'''


def tr_c(cert: Certificate, rule: FixedRateRule) -> str:
    """A C99 translation unit implementing a time-regularised rule (depends only on ``<stddef.h>``).

    Returns
    -------
    str
        C source with ``CERTGEN_T``, ``CERTGEN_S2``, the struct ``certgen_tr`` and ``certgen_tr_init``,
        ``certgen_tr_step`` (bit 0 = y sent, bit 1 = z sent) and ``certgen_tr_switch``. Compile with
        ``-ffp-contract=off``.

    Raises
    ------
    ValueError
        As :func:`tr_python`.
    """
    if rule.kind != "time_regularised":
        raise ValueError(f"not a time-regularised rule: {rule.kind!r}")
    s2 = _s2(rule)
    _check_rule_of(cert, rule)
    const = "/* waiting time (s) after each transmission of a channel */\nstatic const double CERTGEN_T"
    return _c_prelude(_header(cert, rule), rule, s2, const) + """
/* active mode, held values (storage owned by the caller) and the last transmission time of each channel */
typedef struct {
    int mode;
    double *y_d;
    double *z_d;
    size_t ny, nz;
    double t_o, t_c;
} certgen_tr;

/* both channels are sent at time t: y_d, z_d already hold y(t), z(t); returns -1 for a bad mode, else 0 */
static int certgen_tr_init(certgen_tr *r, int mode, double t, double *y_d, size_t ny, double *z_d, size_t nz) {
    if (mode < 0 || mode >= CERTGEN_NMODES) return -1;
    r->mode = mode;
    r->y_d = y_d;
    r->z_d = z_d;
    r->ny = ny;
    r->nz = nz;
    r->t_o = t;
    r->t_c = t;
    return 0;
}

/* evaluate at time t (continuously): bit 0 = y sent, bit 1 = z sent; held values and timers are updated */
static int certgen_tr_step(certgen_tr *r, double t, const double *y, const double *z) {
    int out = 0;
    size_t i;
    if (t - r->t_o >= CERTGEN_T && certgen_exceeds(y, r->y_d, r->ny, CERTGEN_S2[r->mode][0])) {
        for (i = 0; i < r->ny; ++i) r->y_d[i] = y[i];
        r->t_o = t;
        out |= 1;
    }
    if (t - r->t_c >= CERTGEN_T && certgen_exceeds(z, r->z_d, r->nz, CERTGEN_S2[r->mode][1])) {
        for (i = 0; i < r->nz; ++i) r->z_d[i] = z[i];
        r->t_c = t;
        out |= 2;
    }
    return out;
}

/* at a switch of mode at time t: both channels are sent and both timers restart.
 * Returns -1 (and changes nothing) for a mode outside the table, else 0. */
static int certgen_tr_switch(certgen_tr *r, int mode, double t, const double *y, const double *z) {
    size_t i;
    if (mode < 0 || mode >= CERTGEN_NMODES) return -1;
    r->mode = mode;
    for (i = 0; i < r->ny; ++i) r->y_d[i] = y[i];
    for (i = 0; i < r->nz; ++i) r->z_d[i] = z[i];
    r->t_o = t;
    r->t_c = t;
    return 0;
}
"""
