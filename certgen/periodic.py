"""A lower bound to compare with: the largest switching period at which a periodic signal is unstable.

A periodic switching signal that dwells T in each mode has average dwell time T (any N0 >= 1), so if
it destabilises the (unsampled, disturbance-free) linear switched system, no sound ADT certificate can
lie below T. This is a necessary condition, not a certificate. For linear modes with state
z = (x, e), z' = [[A, B], [0, F]] z and jumps z+ = J z, the monodromy matrix of the cycle
p_1 -> p_2 -> ... -> p_k -> p_1 is prod_i J_{p_i p_(i+1)} exp(A_(p_i) T); the signal is unstable when its
spectral radius exceeds 1. Cycles: every ordered cycle of distinct modes of length 2..4 (up to rotation).
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.linalg as sla

from certgen.model import Array, Model

GRID = 240


def _cycles(names: list[str]) -> list[tuple[str, ...]]:
    out = []
    for k in range(2, min(len(names), 4) + 1):
        for perm in itertools.permutations(names, k):
            if perm[0] == min(perm):  # one representative per rotation
                out.append(perm)
    return out


def _unstable(model: Model, mats: dict[str, Array], cycle: tuple[str, ...], T: float) -> bool:
    n = next(iter(mats.values())).shape[0]
    Phi = np.eye(n)
    for i, p in enumerate(cycle):
        q = cycle[(i + 1) % len(cycle)]
        Phi = model.jumps[(p, q)].J @ sla.expm(mats[p] * T) @ Phi
    return float(np.max(np.abs(np.linalg.eigvals(Phi)))) > 1 + 1e-9


def periodic_lower_bound(model: Model, t_max: float) -> float | None:
    """Largest dwell T in (1e-3, t_max] at which some periodic cycle is unstable (bisection-refined), or
    None when every scanned period is stable. Nonlinear modes are skipped (None)."""
    if any(s.nonlinear for s in model.sampled) or any(m.nonlinear for m in model.modes) or len(model.modes) < 2:
        return None
    mats = {m.name: np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]]) for m in model.modes}
    cycles = _cycles(model.mode_names)
    grid = np.geomspace(1e-3, max(t_max, 1e-2), GRID)
    best: float | None = None
    for cyc in cycles:
        flags = [_unstable(model, mats, cyc, float(T)) for T in grid]
        idx = [i for i, f in enumerate(flags) if f]
        if not idx:
            continue
        i = idx[-1]
        lo = float(grid[i])
        if i + 1 < len(grid):
            hi = float(grid[i + 1])
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if _unstable(model, mats, cyc, mid):
                    lo = mid
                else:
                    hi = mid
        best = lo if best is None else max(best, lo)
    return best
