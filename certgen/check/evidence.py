"""Evidence from the true dynamics when no Lyapunov function is found (nonlinear modes).

An infeasible LMI over a polytopic enclosure proves nothing by itself (the enclosure is conservative).
So certgen looks for facts about the real vector field that rule a certificate out, each re-checkable
with plain numpy: an equilibrium other than the origin (then the origin cannot be globally
asymptotically stable), and a point near the origin where the Jacobian has an eigenvalue with positive
real part (local instability of the smooth piece there).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from certgen.certificate import Check
from certgen.model.core import SampledMode


def instability_evidence(sm: SampledMode, which: str) -> tuple[list[str], list[Check]]:
    """Search the unsampled closed loop (``which == 'c'``: x' = f(x, k(x))) or the error dynamics
    (``'o'``) for equilibria other than the origin and unstable linearisations."""
    from certgen.model.core import sampled_functions
    from certgen.model.nonlinear import find_equilibria, unstable_linearisation

    fns = sampled_functions(sm)
    n = sm.cascade.A.shape[0]

    def closed_loop(x: np.ndarray) -> np.ndarray:
        return fns.f(x, fns.k(x))

    def error_dynamics(e: np.ndarray) -> np.ndarray:
        x = np.zeros(n)
        z = x + e
        u = fns.k(z)
        return fns.fo(z, u, fns.h(x)) - fns.f(x, u)

    F: Callable[[np.ndarray], np.ndarray]
    if which == "c":
        F = closed_loop
        label = "x' = f(x, k(x)) (no sampling errors)"
    else:
        F = error_dynamics
        label = "e' at x = 0, d_y = 0"
    reasons: list[str] = []
    checks: list[Check] = []
    names = [f"{'x' if which == 'c' else 'e'}{i + 1}" for i in range(n)]
    for xe in find_equilibria(F, n):
        res = float(np.linalg.norm(F(xe)))
        reasons.append(f"mode '{sm.name}': {label} has an equilibrium other than the origin at "
                       + ", ".join(f"{k} = {v:.12g}" for k, v in zip(names, xe, strict=True))
                       + f" (|rhs| = {res:.2e}), so the origin is not globally asymptotically stable")
        checks.append(Check(name=f"no equilibrium other than the origin of {label}", mode=sm.name,
                            method="falsify", status="failed", worst_margin=-float(np.linalg.norm(xe)), points=0,
                            witness=dict(zip(names, map(float, xe), strict=True)),
                            detail=f"root finding (scipy hybr) on the true vector field; |rhs| = {res:.3e}"))
    hit = unstable_linearisation(F, n)
    if hit is not None:
        x, ev = hit
        lam = max(ev, key=lambda v: v.real)
        reasons.append(f"mode '{sm.name}': the Jacobian of {label} at "
                       + ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, x, strict=True))
                       + f" (near the origin) has the eigenvalue {complex(lam):.6g} with positive real part")
        checks.append(Check(name=f"Jacobian of {label} near the origin is Hurwitz", mode=sm.name, method="falsify",
                            status="failed", worst_margin=-float(lam.real), points=0,
                            witness=dict(zip(names, map(float, x), strict=True)),
                            detail="central finite differences (h = 1e-7) of the true vector field"))
    return reasons, checks
