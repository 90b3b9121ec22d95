"""A lower bound to compare with: the largest switching period at which a periodic signal is unstable.

A periodic switching signal that dwells T in each mode has average dwell time T (any N0 >= 1), so if
it destabilises the (unsampled, disturbance-free) linear switched system, no sound ADT certificate can
lie below T. This is a necessary condition, not a certificate. For linear modes with state
z = (x, e), z' = [[A, B], [0, F]] z and jumps z+ = J z, the monodromy matrix of the cycle
p_1 -> p_2 -> ... -> p_k -> p_1 is prod_i J_{p_i p_(i+1)} exp(A_(p_i) T); the signal is unstable when its
spectral radius exceeds 1. Cycles: every ordered cycle of distinct modes of length 2..4 (up to rotation).
Nonlinear modes have no monodromy matrix: their periodic loop is simulated from small initial states,
renormalised after each cycle, and a positive mean log growth counts as unstable (simulated, not proved).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import scipy.linalg as sla

from certgen.model.core import Model
from certgen.numeric import Array

GRID = 240

#: z(T) from z(0) for one mode's unsampled loop, at the given tolerances
Flow = Callable[..., Array]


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


def periodic_lower_bound(model: Model, t_max: float, simulate: bool = True, key: str | None = None) -> float | None:
    """Largest dwell T in (1e-3, t_max] at which some periodic cycle is unstable (bisection-refined), or
    None when every scanned period is stable. Nonlinear modes: by simulation near the origin
    (:func:`periodic_lower_bound_simulated`) when ``simulate``, else None."""
    if len(model.modes) < 2:
        return None
    if any(s.nonlinear for s in model.sampled) or any(m.nonlinear for m in model.modes):
        return periodic_lower_bound_simulated(model, t_max, key) if simulate else None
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


# --- nonlinear modes: simulation near the origin --------------------------------------------------

SIM_RADIUS = 1e-3
SIM_CYCLES = 8
SIM_GRID = 20
SIM_T_MAX = 20.0
#: a growth seen over SIM_CYCLES is confirmed over this much simulated time (at most SIM_CYCLES_MAX cycles):
#: eight short cycles of a non-normal but stable loop can show transient growth, which is no instability
SIM_CONFIRM_T = 20.0
SIM_CYCLES_MAX = 400


def _nonlinear_flows(model: Model) -> dict[str, Flow] | None:
    """z(T) from z(0) of the unsampled, disturbance-free loop per mode, z = (x, e): exact for a linear mode (a
    sampled mode's loop with exact sampling is its cascade x' = A_c x + B e, e' = F e, e = z - x), CVODES for a
    mode given by expressions (certgen.model.flows)."""
    from certgen.model.flows import LinearFlow, cascade_flow, loop_flow

    n_c = model.n_c
    out: dict[str, Flow] = {}
    for i, m in enumerate(model.modes):
        sym = model.sampled[i].symbolic if model.sampled else None
        if sym is not None:
            out[m.name] = loop_flow(sym)
        elif m.exprs is not None:
            out[m.name] = cascade_flow(m.exprs)
        else:
            out[m.name] = LinearFlow(np.block([[m.A, m.B], [np.zeros((m.F.shape[0], n_c)), m.F]]))
    return out


def _unstable_sim(model: Model, fields: dict[str, Flow], cycle: tuple[str, ...], T: float) -> bool:
    """Growth over SIM_CYCLES cycles, confirmed over about SIM_CONFIRM_T of simulated time."""
    if _growth(model, fields, cycle, T) <= 1e-3:
        return False
    cycles = int(min(max(SIM_CONFIRM_T / (len(cycle) * T), SIM_CYCLES), SIM_CYCLES_MAX))
    return _growth(model, fields, cycle, T, cycles=cycles) > 1e-3


def _growth(model: Model, fields: dict[str, Flow], cycle: tuple[str, ...], T: float, seed: int = 0,
            cycles: int = SIM_CYCLES) -> float:
    """Mean log growth per cycle of the periodic switched loop from small initial states (renormalised to
    SIM_RADIUS after every cycle): > 0 means the periodic signal destabilises the loop near the origin."""
    rng = np.random.default_rng(seed)
    dim = model.n_c + model.n_o
    worst = -np.inf
    for _ in range(1):  # a generic direction: the growth rate of the cycle does not depend on it
        z = rng.standard_normal(dim)
        z *= SIM_RADIUS / np.linalg.norm(z)
        logs = []
        for _ in range(cycles):
            z0 = np.linalg.norm(z)
            for i, p in enumerate(cycle):
                q = cycle[(i + 1) % len(cycle)]
                z = model.jumps[(p, q)].J @ fields[p](z, T, rtol=1e-7, atol=1e-12 * SIM_RADIUS)
            nz = float(np.linalg.norm(z))
            logs.append(np.log(max(nz, 1e-300) / z0))
            z *= SIM_RADIUS / max(nz, 1e-300)
        worst = max(worst, float(np.mean(logs[cycles // 2 :])))
    return worst


_SIM_CACHE: dict[tuple[str, float], float | None] = {}


def periodic_lower_bound_simulated(model: Model, t_max: float, key: str | None = None) -> float | None:
    """:func:`simulated_lower`, memoised by ``key`` (the spec's sha256; the simulation is deterministic):
    one analysis asks for each design once (tests/test_single_pass.py counts it); the memo serves repeated
    analyses of the same numbers in one process (``validate`` over specs that share modes, the test suite)."""
    if key is None:
        return simulated_lower(model, t_max)
    k = (key, t_max)
    if k not in _SIM_CACHE:
        _SIM_CACHE[k] = simulated_lower(model, t_max)
    return _SIM_CACHE[k]


def simulated_lower(model: Model, t_max: float) -> float | None:
    """For nonlinear modes: the largest dwell T on a log grid at which a simulated periodic cycle grows near
    the origin (a necessary condition for local, hence global, asymptotic stability; simulated, not
    proved, and only as fine as the grid)."""
    fields = _nonlinear_flows(model)
    if fields is None or len(model.modes) < 2:
        return None
    cycles = [c for c in _cycles(model.mode_names) if len(c) <= 3]
    # long dwells are the expensive ones to simulate and, with every mode stable, the unlikely ones to
    # destabilise: the scan stops at SIM_T_MAX (a lower bound found below it is still a lower bound)
    grid = np.geomspace(1e-2, min(max(t_max, 0.1), SIM_T_MAX), SIM_GRID)
    best: float | None = None
    for cyc in cycles:
        # from long dwell to short: the first unstable period is the largest one on the grid
        for k in range(len(grid) - 1, -1, -1):
            T = float(grid[k])
            if best is not None and T <= best:
                break
            if _unstable_sim(model, fields, cyc, T):
                lo, hi = T, float(grid[k + 1]) if k + 1 < len(grid) else T
                for _ in range(6):  # refine towards the next, stable, grid point
                    mid = 0.5 * (lo + hi)
                    if _unstable_sim(model, fields, cyc, mid):
                        lo = mid
                    else:
                        hi = mid
                best = lo
                break
    return best
