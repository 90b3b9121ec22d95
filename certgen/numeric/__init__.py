"""The ground floor: array type, tolerances, directed rounding and the generalised eigenvalue of a jump.

Everything here is pure numpy/scipy and imports nothing else from certgen except the error tree, so every
stage may use it. ``exact`` (rational arithmetic) and ``interval`` (interval arithmetic) are its siblings.

Tolerances (one place, docs/derivations.md §7):

* ``SAFETY = 1e-9``: relative safety factor on floating-point constants (rates times (1 - SAFETY), gains and
  chi times (1 + SAFETY)).
* ``TOL = 1e-9``: relative slack of a sampled-grid check (margin >= -TOL * scale counts as satisfied).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from certgen.errors import NumericalError

Array = NDArray[np.float64]

SAFETY = 1e-9
TOL = 1e-9


def round_up(x: float, ulps: int = 4) -> float:
    """x raised by a few ulps: log and division are correctly rounded to within an ulp each."""
    for _ in range(ulps):
        x = math.nextafter(x, math.inf)
    return x


def fmt_up(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, rounded up: how a certified upper bound (tau_a > ...) is printed in
    a claim, so that the printed number is never below the proved one (``%.4g`` rounds 7.78518 to 7.785)."""
    return _fmt_directed(x, digits, up=True)


def fmt_down(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, rounded down: how a certified lower bound is printed."""
    return _fmt_directed(x, digits, up=False)


def _fmt_directed(x: float, digits: int, up: bool) -> str:
    def safe(text: str) -> bool:
        return float(text) >= x if up else float(text) <= x

    text = f"{x:.{digits}g}"
    if not math.isfinite(x) or x == 0 or safe(text):
        return text
    rnd = math.ceil if up else math.floor
    e = math.floor(math.log10(abs(x))) - digits + 1
    for k in range(2):  # a carry (9.9996 -> 10.00) can move the exponent once
        text = f"{rnd(x / 10.0 ** (e + k)) * 10.0 ** (e + k):.{digits}g}"
        if safe(text):
            return text
    return f"{x:.17g}"


def lmin(M: Array) -> float:
    """Smallest eigenvalue of a symmetric matrix."""
    return float(np.linalg.eigvalsh(M).min())


def lmax(M: Array) -> float:
    """Largest eigenvalue of a symmetric matrix."""
    return float(np.linalg.eigvalsh(M).max())


def norm2(M: Array) -> float:
    """Spectral norm (0 for an empty matrix)."""
    return float(np.linalg.norm(M, 2)) if M.size else 0.0


def exact_chi(N: Array, M: Array) -> float:
    """Smallest verified chi with chi M - N >= 0 (M > 0): the top generalised eigenvalue, rounded up.

    The candidate is raised by a relative 1e-9, then 10x more until lambda_min(chi M - N) >= 0 holds
    in floating point. This is the exact jump gain of docs/derivations.md §3 ("Exact jump gain").
    """
    import scipy.linalg as sla

    lam = float(sla.eigh(N, M, eigvals_only=True).max())
    bump = 1e-9
    for _ in range(8):
        chi = lam + bump * max(abs(lam), 1e-12)
        if lmin(chi * M - N) >= 0:
            return chi
        bump *= 10
    raise NumericalError(f"could not verify the jump gain chi = {lam:.6g} (chi M - N not PSD)")
