"""Check stage: every inequality the certificate relies on, by eigenvalues and on sampled points.

Grid checks evaluate the *real* vector field through casadi, in fixed-size chunks (``Function.map``),
so memory is bounded by the chunk. A margin is ``rhs - lhs`` of the inequality divided by |w|^2 (w the
sampled point), which makes margins comparable across radii; a check fails when its worst margin is
below ``-TOL``. Points: spheres of radii 1e-3 ... 1e3, a box, and the coordinate axes, from a fixed
seed (determinism). Status words: eigenvalue and grid checks are ``passed`` (floating point, no
rigorous error bound), violations are ``failed`` with the witness.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from certgen.certificate import Check
from certgen.model import Array

TOL = 1e-9
RADII = (1e-3, 1e-1, 1.0, 1e1, 1e3)
CHUNK = 4096
DEFAULT_POINTS = 20_000


def sample_points(dim: int, count: int, seed: int = 0) -> Array:
    """Deterministic sample of ``count`` points in R^dim: spheres of several radii, a box, the axes."""
    rng = np.random.default_rng(seed)
    axes = np.concatenate([np.eye(dim), -np.eye(dim)], axis=0)
    n_sphere = max(count - axes.shape[0], len(RADII)) * 4 // 5
    n_box = max(count - axes.shape[0] - n_sphere, 1)
    g = rng.standard_normal((n_sphere, dim))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    radii = np.array(RADII)[np.arange(n_sphere) % len(RADII)]
    box = rng.uniform(-10.0, 10.0, (n_box, dim))
    return np.concatenate([axes, g * radii[:, None], box], axis=0)


@dataclass(frozen=True)
class GridResult:
    worst: float
    witness: Array
    points: int


def grid_evaluate(margin: Callable[[object], object], dim: int, pts: Array) -> GridResult:
    """Evaluate a casadi expression builder ``margin(w)`` on ``pts`` (rows), normalised by |w|^2."""
    import casadi as ca

    w = ca.SX.sym("w", dim)
    expr = margin(w) / (ca.sumsqr(w) + 1e-300)
    f = ca.Function("margin", [w], [expr])
    chunk = min(CHUNK, pts.shape[0])
    fm = f.map(chunk, "serial")
    worst = np.inf
    arg = 0
    total = pts.shape[0]
    for start in range(0, total, chunk):
        block = pts[start : start + chunk]
        k = block.shape[0]
        if k < chunk:
            block = np.concatenate([block, np.repeat(block[-1:], chunk - k, axis=0)], axis=0)
        vals = np.asarray(fm(block.T)).ravel()[:k]
        i = int(np.argmin(vals))
        if vals[i] < worst:
            worst, arg = float(vals[i]), start + i
    return GridResult(worst, pts[arg], total)


def grid_check(
    name: str,
    mode: str | None,
    margin: Callable[[object], object],
    coords: Sequence[str],
    pts: Array,
    detail: str = "",
) -> Check:
    """A grid check with its worst margin and, on failure, the witness (named coordinates)."""
    res = grid_evaluate(margin, len(coords), pts)
    failed = res.worst < -TOL
    witness = {c: float(v) for c, v in zip(coords, res.witness, strict=True)} if failed else None
    return Check(name=name, mode=mode, method="grid", status="failed" if failed else "passed",
                 worst_margin=res.worst, points=res.points, witness=witness, detail=detail)


def psd_check(name: str, mode: str | None, M: Array, detail: str = "", scale: float | None = None) -> Check:
    """``M >= 0`` by its smallest eigenvalue (relative to ``scale``, default ||M||)."""
    M = 0.5 * (M + M.T)
    lam = float(np.linalg.eigvalsh(M).min())
    s = scale if scale is not None else max(float(np.linalg.norm(M, 2)), 1e-300)
    ok = lam >= -TOL * s
    return Check(name=name, mode=mode, method="lmi", status="passed" if ok else "failed",
                 worst_margin=lam, points=0, witness=None, detail=detail)


def pd_check(name: str, mode: str | None, M: Array, detail: str = "") -> Check:
    """``M > 0`` by its smallest eigenvalue."""
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    return Check(name=name, mode=mode, method="lmi", status="passed" if lam > 0 else "failed",
                 worst_margin=lam, points=0, witness=None, detail=detail)


def quad(M: Array, v: object) -> object:
    """v' M v for a casadi column vector v."""
    import casadi as ca

    return ca.dot(v, ca.mtimes(ca.DM(M), v))


def mat(M: Array, v: object) -> object:
    import casadi as ca

    return ca.mtimes(ca.DM(M), v)


def _split(w: object, sizes: Sequence[int]) -> list[object]:
    out, k = [], 0
    for s in sizes:
        out.append(w[k : k + s])  # type: ignore[index]
        k += s
    return out


def cascade_checks(model: object, gains: Sequence[object], sb: object, points: int = DEFAULT_POINTS,
                   seed: int = 0) -> list[Check]:
    """Every inequality that Corollary 1 / Theorem 1 uses, by eigenvalues and on sampled points.

    Per mode: P_o, P_c > 0 and Q_o, Q_c > 0 (lmi); V_o' <= -a_o V_o + gamma_o |d|^2,
    V_c' <= -a_c V_c + gamma_c V_o and V_p' <= -a_p V_p + gamma_p |d|^2 along the real vector field
    (grid), the last also as a matrix inequality (lmi). Per switch p -> q:
    V_q(J z + E d) <= chi_bar V_p(z) + rho |d|^2 (lmi and grid).
    """
    import scipy.linalg as sla

    from certgen.bounds import ModeGains, SwitchBound
    from certgen.model import Model

    assert isinstance(model, Model) and isinstance(sb, SwitchBound)
    nc, no, nd = model.n_c, model.n_o, model.n_d
    xs = [f"x{i + 1}" for i in range(nc)]
    es = [f"e{i + 1}" for i in range(no)]
    ds = [f"d{i + 1}" for i in range(nd)]
    out: list[Check] = []
    by_name: dict[str, ModeGains] = {}
    for mode, g in zip(model.modes, gains, strict=True):
        assert isinstance(g, ModeGains)
        by_name[g.name] = g
        for label, sol in (("o", g.lyap_o), ("c", g.lyap_c)):
            out.append(pd_check(f"P_{label} > 0", g.name, sol.P))
            out.append(pd_check(f"Q_{label} = -(A'P_{label} + P_{label}A) > 0", g.name, sol.Q))
        Po, Pc, w = g.P_o, g.P_c, g.weight

        def vo_margin(v: object, mode: object = mode, g: ModeGains = g) -> object:
            e, d = _split(v, (no, nd))
            edot = mat(mode.F, e) + mat(mode.G, d)  # type: ignore[attr-defined]
            vdot = 2 * _dot(e, mat(g.P_o, edot))
            return -g.a_o * quad(g.P_o, e) + g.gamma_o * _sumsqr(d) - vdot

        def vc_margin(v: object, mode: object = mode, g: ModeGains = g) -> object:
            x, e = _split(v, (nc, no))
            xdot = mat(mode.A, x) + mat(mode.B, e)  # type: ignore[attr-defined]
            return -g.a_c * quad(g.P_c, x) + g.gamma_c * quad(g.P_o, e) - 2 * _dot(x, mat(g.P_c, xdot))

        def vp_margin(v: object, mode: object = mode, g: ModeGains = g) -> object:
            x, e, d = _split(v, (nc, no, nd))
            xdot = mat(mode.A, x) + mat(mode.B, e)  # type: ignore[attr-defined]
            edot = mat(mode.F, e) + mat(mode.G, d)  # type: ignore[attr-defined]
            vp = g.weight * quad(g.P_o, e) + quad(g.P_c, x)
            vdot = 2 * g.weight * _dot(e, mat(g.P_o, edot)) + 2 * _dot(x, mat(g.P_c, xdot))
            return -g.a_p * vp + g.gamma_p * _sumsqr(d) - vdot

        pts_o = sample_points(no + nd, points, seed)
        pts_c = sample_points(nc + no, points, seed + 1)
        pts_p = sample_points(nc + no + nd, points, seed + 2)
        out.append(grid_check("V_o' <= -a_o V_o + gamma_o |d|^2", g.name, vo_margin, es + ds, pts_o))
        out.append(grid_check("V_c' <= -a_c V_c + gamma_c V_o", g.name, vc_margin, xs + es, pts_c))
        out.append(grid_check("V_p' <= -a_p V_p + gamma_p |d|^2", g.name, vp_margin, xs + es + ds, pts_p))
        # the same inequality as a quadratic form in (x, e, d): it holds iff this matrix is <= 0
        Z = np.zeros
        big = np.block([
            [mode.A.T @ Pc + Pc @ mode.A + g.a_p * Pc, Pc @ mode.B, Z((nc, nd))],
            [mode.B.T @ Pc, w * (mode.F.T @ Po + Po @ mode.F) + g.a_p * w * Po, w * Po @ mode.G],
            [Z((nd, nc)), w * mode.G.T @ Po, -g.gamma_p * np.eye(nd)],
        ])
        out.append(psd_check("V_p' <= -a_p V_p + gamma_p |d|^2 (as a matrix inequality)", g.name, -big))
    for (p, q), jump in sorted(model.jumps.items()):
        gp, gq = by_name[p], by_name[q]
        Mp, Mq = gp.M(), gq.M()
        rho = sb.rho if np.any(jump.E) else 0.0
        chi = sb.chi_bar

        def jump_margin(v: object, jump: object = jump, Mp: Array = Mp, Mq: Array = Mq,
                        rho: float = rho, chi: float = chi) -> object:
            z, d = _split(v, (nc + no, nd))
            zp = mat(jump.J, z) + mat(jump.E, d)  # type: ignore[attr-defined]
            return chi * quad(Mp, z) + rho * _sumsqr(d) - quad(Mq, zp)

        pts = sample_points(nc + no + nd, points, seed + 3)
        label = f"{p}->{q}"
        out.append(grid_check("V_q(x+, e+) <= chi_bar V_p(x, e) + rho |d|^2", label, jump_margin,
                              xs + es + ds, pts))
        if not np.any(jump.E):
            out.append(psd_check("chi_bar M_p - J'M_q J >= 0", label, chi * Mp - jump.J.T @ Mq @ jump.J))
        else:
            big = sla.block_diag(chi * Mp, rho * np.eye(nd))
            JE = np.hstack([jump.J, jump.E])
            out.append(psd_check("[chi_bar M_p, 0; 0, rho I] - [J E]'M_q[J E] >= 0", label,
                                 big - JE.T @ Mq @ JE))
    return out


def _dot(a: object, b: object) -> object:
    import casadi as ca

    return ca.dot(a, b)


def _sumsqr(a: object) -> object:
    import casadi as ca

    return ca.sumsqr(a)
