"""Periodic sampling baseline for observer-based sampled-data switched loops.

Computes, for linear modes with a Luenberger observer and both channels sampled every ``h``:

* :func:`hstar` -- the exact maximal sampling period ``h*`` of one mode (monodromy scan + bisection;
  :func:`hstar_state_feedback` is the same scan for sampled state feedback);
* :func:`certify_periodic` -- a clock-dependent quadratic Lyapunov certificate of the switched loop at a
  given ``h``, with an average-dwell-time (ADT) bound ``tau_a``, a decay rate and a state gain, every
  number re-verified from the returned matrices;
* :func:`best_certified_period` -- the largest ``h`` (found by search) that :func:`certify_periodic`
  certifies, optionally with ``tau_a <= tau_a_max``;
* :func:`simulate_periodic` -- an independent ODE simulation of the raw sampled loop.

The model, per mode ``p``::

    plant      x' = A x + B u_d,          y = C x
    observer   z' = A z + B u_d + L (y_d - C z)
    controller u_d = -K z_d               (held between samples)

Both channels are sampled every ``h`` at the same instants (``y_d := C x``, ``z_d := z``); a switch of
mode resamples both channels and restarts the sampling clock.

Solver: cvxpy with Clarabel; any status other than ``optimal`` counts as infeasible.

Notes
-----
Every formula is derived in docs/periodic_sampling.md, which also separates what is proved from what is
only verified numerically.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg as sla

from certgen.certificate import HSTAR_SCAN_LIMIT
from certgen.design.min_bound import (
    CLARABEL_DEFAULTS,
    BisectionGrid,
    first_feasible_index,
    predict_index,
    solve_status,
)

FloatArray = npt.NDArray[np.float64]

#: relative inflation applied to verified gains, deflation applied to verified rates (float rounding of
#: eigenvalue / norm computations is ~1e-15 relative; 1e-9 leaves a wide margin, as in certgen §1).
_GAIN_INFLATE: float = 1.0 + 1e-9
_RATE_DEFLATE: float = 1.0 - 1e-9


# ---------------------------------------------------------------------------------------------------
# Model
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Mode:
    """One linear mode of the sampled-data loop.

    Parameters
    ----------
    A, B, C, K, L : ndarray
        Plant ``(A, B, C)`` (n x n, n x m, p x n), controller gain ``K`` (m x n, ``u = -K z``) and
        observer gain ``L`` (n x p).
    name : str
        Label used in reports.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    K: FloatArray
    L: FloatArray
    name: str = ""

    @staticmethod
    def make(A: npt.ArrayLike, B: npt.ArrayLike, C: npt.ArrayLike, K: npt.ArrayLike,
             L: npt.ArrayLike, name: str = "") -> Mode:
        """Build a mode from array-likes, checking dimensions."""
        a = np.atleast_2d(np.asarray(A, dtype=float))
        b = np.atleast_2d(np.asarray(B, dtype=float))
        c = np.atleast_2d(np.asarray(C, dtype=float))
        k = np.atleast_2d(np.asarray(K, dtype=float))
        l_ = np.atleast_2d(np.asarray(L, dtype=float))
        n = a.shape[0]
        if a.shape != (n, n) or b.shape[0] != n or c.shape[1] != n:
            raise ValueError("inconsistent plant dimensions")
        if k.shape != (b.shape[1], n) or l_.shape != (n, c.shape[0]):
            raise ValueError("inconsistent K or L dimensions")
        return Mode(a, b, c, k, l_, name)


@dataclass(frozen=True)
class LoopMatrices:
    """Augmented matrices of one mode on ``xi = (x, z, y_d, z_d)``.

    Attributes
    ----------
    F : ndarray
        Flow matrix between samples, ``xi' = F xi``.
    R : ndarray
        Sampling reset, ``xi+ = R xi`` (``y_d := C x``, ``z_d := z``).
    S : ndarray
        Selector ``w = S xi = (x, z)`` (orthonormal rows).
    T : ndarray
        Lift of a post-sample state, ``xi+ = T w``; ``R = T S`` and ``S T = I``.
    Acl : ndarray
        Unsampled (h -> 0) closed loop on ``w = (x, z)``.
    """

    F: FloatArray
    R: FloatArray
    S: FloatArray
    T: FloatArray
    Acl: FloatArray


def loop_matrices(A: FloatArray, B: FloatArray, C: FloatArray, K: FloatArray,
                  L: FloatArray) -> LoopMatrices:
    """Augmented flow / reset matrices of the periodically sampled loop (docs/periodic_sampling.md §1).

    Parameters
    ----------
    A, B, C, K, L : ndarray
        Mode data, as in :class:`Mode`.

    Returns
    -------
    LoopMatrices
    """
    n = A.shape[0]
    p = C.shape[0]
    N = 3 * n + p
    ix, iz, iy, id_ = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + p), slice(2 * n + p, N)
    BK = B @ K
    F = np.zeros((N, N))
    F[ix, ix] = A
    F[ix, id_] = -BK
    F[iz, iz] = A - L @ C
    F[iz, iy] = L
    F[iz, id_] = -BK
    # y_d and z_d rows stay zero: the held values do not move between samples.
    T = np.zeros((N, 2 * n))
    T[ix, 0:n] = np.eye(n)
    T[iz, n:2 * n] = np.eye(n)
    T[iy, 0:n] = C
    T[id_, n:2 * n] = np.eye(n)
    S = np.zeros((2 * n, N))
    S[:, 0:2 * n] = np.eye(2 * n)
    R = T @ S
    Acl = np.block([[A, -BK], [L @ C, A - BK - L @ C]])
    return LoopMatrices(F, R, S, T, Acl)


def monodromy(A: FloatArray, B: FloatArray, C: FloatArray, K: FloatArray, L: FloatArray,
              h: float) -> FloatArray:
    """Full monodromy ``M(h) = R expm(F h)`` mapping post-sample state to post-sample state.

    The order matters: the state flows for ``h`` *then* is resampled. Its spectrum is that of
    :func:`reduced_monodromy` plus ``p + n`` zeros (the held channels are overwritten each sample).
    """
    lm = loop_matrices(A, B, C, K, L)
    return np.asarray(lm.R @ sla.expm(lm.F * h), dtype=np.float64)


def reduced_monodromy(lm: LoopMatrices, h: float) -> FloatArray:
    """``Phi(h) = S expm(F h) T`` on ``w = (x, z)`` at sampling instants (same nonzero spectrum)."""
    return np.asarray(lm.S @ sla.expm(lm.F * h) @ lm.T, dtype=np.float64)


def spectral_radius(M: FloatArray) -> float:
    """Largest eigenvalue modulus."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


# ---------------------------------------------------------------------------------------------------
# 1. Exact maximal sampling period h*
# ---------------------------------------------------------------------------------------------------


def hstar(A: npt.ArrayLike, B: npt.ArrayLike, C: npt.ArrayLike, K: npt.ArrayLike,
          L: npt.ArrayLike, *, dh: float = 1e-3, h_max: float = HSTAR_SCAN_LIMIT,
          tol: float = 1e-10) -> tuple[float, dict[str, Any]]:
    """Maximal allowable sampling period of one mode, by monodromy.

    ``h* = sup{h : rho(Phi(h')) < 1 for every scan point h' = k dh <= h}``, refined by bisection in
    the first grid cell where ``rho`` reaches 1. Grid points are checked, not the whole interval:
    a dip of ``rho`` above 1 narrower than ``dh`` would be missed (``rho`` is not monotone in ``h``).

    Parameters
    ----------
    A, B, C, K, L : array_like
        Mode data.
    dh : float
        Scan resolution (uniform grid ``dh, 2 dh, ...``).
    h_max : float
        Scan limit; if no crossing is found below it, ``h_star = h_max`` and
        ``details['crossing_found'] = False``.
    tol : float
        Bisection tolerance on ``h`` inside the bracketing cell.

    Returns
    -------
    h_star : float
        Lower end of the final bisection bracket (``rho < 1`` there); 0 if the unsampled loop is not
        Hurwitz.
    details : dict
        ``bracket`` (stable, unstable) after bisection, ``grid_bracket``, ``resolution``,
        ``n_scan_points`` (all stable), ``max_rho_scan``, ``acl_hurwitz``, ``acl_abscissa``,
        ``crossing_found``, ``n_expm``.
    """
    m = Mode.make(A, B, C, K, L)
    lm = loop_matrices(m.A, m.B, m.C, m.K, m.L)
    abscissa = float(np.max(np.linalg.eigvals(lm.Acl).real))
    details: dict[str, Any] = {"resolution": dh, "tol": tol, "acl_abscissa": abscissa,
                               "acl_hurwitz": abscissa < 0.0}
    # Phi(h) = I + h Acl + O(h^2): for small h, rho(Phi) ~ exp(h * abscissa). A non-Hurwitz Acl makes
    # every small h unstable (or marginal), so h* = 0 and no scan is meaningful.
    if abscissa >= 0.0:
        details.update(bracket=(0.0, 0.0), grid_bracket=(0.0, dh), n_scan_points=0,
                       max_rho_scan=float("nan"), crossing_found=True, n_expm=0)
        return 0.0, details

    h_star, scan = _first_crossing(lm.F, lm.S, lm.T, dh=dh, h_max=h_max, tol=tol)
    details.update(scan)
    return h_star, details


def hstar_per_mode(model: Any) -> dict[str, float | None]:
    """h*_p of every linear sampled mode of ``model`` by :func:`hstar` (None for a nonlinear mode, a mode over a
    parameter box or an unbounded scan): the numbers of ``sampling.periodic.h_star_modes`` and the ceiling of the
    rule search."""
    import warnings

    out: dict[str, float | None] = {}
    for sm in model.sampled:
        h: float | None = None
        if not sm.nonlinear and not sm.family:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                h = float(hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0])
            h = h if math.isfinite(h) else None
        out[sm.name] = h
    return out


def box_hstar_estimates(model: Any) -> dict[str, float | None]:
    """Per linear mode of a model over a parameter box, the smallest h*_p at the box's vertices and sampled
    parameter points (an estimate from above of the box's h*, evidence only: e^{A h} is not affine in A); None for
    a nonlinear mode or an unbounded scan. Deterministic in the model (the baseline and the rule search's ceiling
    both use it)."""
    import warnings

    out: dict[str, float | None] = {}
    for sm in model.sampled:
        if sm.nonlinear:
            continue
        loops = [*sm.loops(), *(sm.samples or ())]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            hs = [float(hstar(lp.A, lp.B, lp.C, lp.K, lp.L)[0]) for lp in loops]
        out[sm.name] = min(hs) if hs and all(math.isfinite(h) for h in hs) else None
    return out


def _first_crossing(F: FloatArray, Sel: FloatArray, Lift: FloatArray, *, dh: float, h_max: float,
                    tol: float) -> tuple[float, dict[str, Any]]:
    """Scan ``rho(Sel expm(F h) Lift)`` on ``h = dh, 2 dh, ...`` for the first ``rho >= 1``, then bisect.

    The product ``expm(F dh)^k`` is re-anchored with a fresh ``expm(F k dh)`` every 64 steps (so
    rounding in the product does not accumulate through the unstable open-loop blocks), and every
    candidate crossing is confirmed with a direct ``expm``.
    """

    def rho(h: float) -> float:
        return spectral_radius(Sel @ sla.expm(F * h) @ Lift)

    n_expm = 1
    k_max = int(math.floor(h_max / dh))
    E_step = sla.expm(F * dh)
    E = np.eye(F.shape[0])
    max_rho = 0.0
    h_lo, h_hi = 0.0, float("nan")
    found = False
    for k in range(1, k_max + 1):
        h = k * dh
        if k % 64 == 0:
            E = sla.expm(F * h)
            n_expm += 1
        else:
            E = E @ E_step
        r = spectral_radius(Sel @ E @ Lift)
        if r >= 1.0:
            r = rho(h)
            n_expm += 1
        if r >= 1.0:
            h_hi = h
            found = True
            break
        max_rho = max(max_rho, r)
        h_lo = h
    out: dict[str, Any] = {"grid_bracket": (h_lo, h_hi), "n_scan_points": int(round(h_lo / dh)),
                           "max_rho_scan": max_rho, "crossing_found": found}
    if not found:
        out.update(bracket=(h_lo, float("nan")), n_expm=n_expm)
        return h_lo, out
    lo, hi = h_lo, h_hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        n_expm += 1
        if rho(mid) < 1.0:
            lo = mid
        else:
            hi = mid
    out.update(bracket=(lo, hi), n_expm=n_expm)
    return lo, out


def hstar_state_feedback(A: npt.ArrayLike, B: npt.ArrayLike, K: npt.ArrayLike, *, dh: float = 1e-3,
                         h_max: float = 20.0, tol: float = 1e-10) -> tuple[float, dict[str, Any]]:
    """Same scan for sampled *state* feedback ``u_d = -K x(t_k)`` (reference only; no observer).

    Augmented ``(x, u_d)``: flow ``[[A, B], [0, 0]]``, post-sample lift ``x -> (x, -K x)``.
    """
    a = np.atleast_2d(np.asarray(A, dtype=float))
    b = np.atleast_2d(np.asarray(B, dtype=float))
    k = np.atleast_2d(np.asarray(K, dtype=float))
    n, m = b.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = a, b
    Sel = np.hstack([np.eye(n), np.zeros((n, m))])
    Lift = np.vstack([np.eye(n), -k])
    return _first_crossing(F, Sel, Lift, dh=dh, h_max=h_max, tol=tol)


# ---------------------------------------------------------------------------------------------------
# 2. Certified periodic sampling with an ADT bound
# ---------------------------------------------------------------------------------------------------


@dataclass
class PeriodicCertificate:
    """Result of :func:`certify_periodic`.

    Attributes
    ----------
    ok : bool
        True iff every number below was verified from the returned ``X`` (never from solver output).
    h : float
        Sampling period.
    tau_a_bound : float
        GUES for every switching signal with ADT ``tau_a > tau_a_bound`` (any ``N0``); 0 for one mode.
    a : float
        Verified common decay rate of ``V`` (``V(t) <= e^{-a t} V(0)`` between switches).
    mu : float
        Verified sound upper bound of the switch gain ``sup_s V_q(after) / V_p(before)``.
    rho : list of float
        Verified per-mode contraction ``sqrt(lambda_max(Phi' X Phi, X))`` per sample.
    X : list of ndarray
        Lyapunov matrices on ``w = (x, z)``, one per mode.
    mu_grid : float
        Largest gain on the verification grid (a lower bound of the true sup; ``mu`` is above it).
    state_gain : float
        ``kappa^2`` with ``|xi(t)| <= kappa sqrt(mu^N0) exp(-(a - ln(mu)/tau_a) t / 2) |(x0, z0)|``
        for the continuous-time augmented state (docs/periodic_sampling.md §3.5).
    solves : int
        Number of SDP solves; ``solves_failed`` counts non-optimal statuses (treated as infeasible).
    seconds : float
        Wall time.
    reason : str
        Why ``ok`` is False, or "".
    """

    ok: bool
    h: float
    tau_a_bound: float = float("inf")
    a: float = 0.0
    mu: float = float("inf")
    rho: list[float] = field(default_factory=list)
    X: list[FloatArray] = field(default_factory=list)
    mu_grid: float = float("inf")
    state_gain: float = float("inf")
    solves: int = 0
    solves_failed: int = 0
    seconds: float = 0.0
    reason: str = ""


class _JointLMI:
    """Parametrised feasibility SDP in ``X_1..X_P`` (compiled once per ``h``).

    Constraints (docs/periodic_sampling.md §3): ``X_p >= I``; ``rho^2 X_p - Phi_p' X_p Phi_p >= 0``; and for
    ``p != q`` and grid points ``s_i``: ``mu X_p - c_i Phi_p(s_i)' X_q Phi_p(s_i) >= 0`` with
    ``c_i = exp(a s_i)``. ``rho^2 = exp(-a h)``, ``c`` and ``mu`` are cvxpy parameters.
    """

    def __init__(self, Phis: Sequence[FloatArray], Phis_grid: Sequence[Sequence[FloatArray]]) -> None:
        import cvxpy

        cp: Any = cvxpy  # untyped for mypy; imported here because it is heavy
        self.cp = cp
        self.P = len(Phis)
        d = Phis[0].shape[0]
        n_grid = len(Phis_grid[0])
        self.X = [cp.Variable((d, d), symmetric=True) for _ in range(self.P)]
        self.rho2 = cp.Parameter(nonneg=True)
        self.mu = cp.Parameter(nonneg=True)
        self.c = cp.Parameter(n_grid, nonneg=True)
        eye = np.eye(d)
        cons: list[Any] = []
        for p in range(self.P):
            Xp = self.X[p]
            cons.append(Xp >> eye)
            G = Phis[p].T @ Xp @ Phis[p]
            cons.append(self.rho2 * Xp - 0.5 * (G + G.T) >> 0)
            if self.P > 1:
                for q in range(self.P):
                    if q == p:
                        continue
                    for i in range(n_grid):
                        Ph = Phis_grid[p][i]
                        H = Ph.T @ self.X[q] @ Ph
                        cons.append(self.mu * Xp - self.c[i] * 0.5 * (H + H.T) >> 0)
        self.prob = cp.Problem(cp.Minimize(0), cons)
        self.solves = 0
        self.failed = 0

    def feasible(self, rho2: float, mu: float, c: FloatArray) -> list[FloatArray] | None:
        """Solve; return the X's on status ``optimal`` only (anything else counts as infeasible)."""
        self.rho2.value = rho2
        self.mu.value = mu
        self.c.value = c
        self.solves += 1
        status = solve_status(self.prob, CLARABEL_DEFAULTS)
        if status != "optimal":
            # "optimal_inaccurate" and friends are treated as infeasible (counted in `failed`)
            self.failed += status == "failed"
            return None
        return [np.asarray(0.5 * (x.value + x.value.T), dtype=np.float64) for x in self.X]


def _chol_upper(X: FloatArray) -> FloatArray | None:
    """``Y`` with ``X = Y' Y`` (so ``w' X w = |Y w|^2``), or None if X is not positive definite."""
    try:
        return np.asarray(sla.cholesky(X, lower=False))
    except np.linalg.LinAlgError:
        return None


def verified_rho(Phi: FloatArray, X: FloatArray) -> float:
    """``sqrt(lambda_max(Phi' X Phi, X))``, inflated by 1e-9 relative; ``inf`` if X is not PD."""
    Y = _chol_upper(X)
    if Y is None:
        return float("inf")
    Yi = sla.solve_triangular(Y, np.eye(Y.shape[0]), lower=False)
    return float(np.linalg.norm(Y @ Phi @ Yi, 2)) * _GAIN_INFLATE


def expm_grid(F: FloatArray, h: float, n_grid: int) -> FloatArray:
    """``expm(F s_i)`` at ``s_i = i h / n_grid``, ``i = 0..n_grid``, stacked (n_grid+1, N, N).

    Stepping by ``expm(F delta)`` with a fresh ``expm`` every 128 steps, so that product rounding does
    not accumulate (relative error stays ~1e-13, covered by the 1e-9 inflation of the verified gain).
    """
    delta = h / n_grid
    E_step = sla.expm(F * delta)
    out = np.empty((n_grid + 1,) + F.shape)
    out[0] = np.eye(F.shape[0])
    for i in range(1, n_grid + 1):
        out[i] = sla.expm(F * (i * delta)) if i % 128 == 0 else out[i - 1] @ E_step
    return out


def sup_jump_gain(lm_p: LoopMatrices, X_p: FloatArray, X_q: FloatArray, a: float, h: float,
                  n_grid: int = 4000, E_grid: FloatArray | None = None) -> tuple[float, float]:
    """Sound upper bound of ``mu_pq = sup_{s in [0,h]} e^{a s} lambda_max(Phi_p(s)' X_q Phi_p(s), X_p)``.

    With ``X = Y'Y``, ``g(s) = ||Y_q Phi_p(s) Y_p^{-1}||`` and ``mu(s) = e^{a s} g(s)^2``. On a cell
    ``[s_i, s_i + delta]``, ``Phi_p(s_i + tau) = S e^{F tau} e^{F s_i} T`` and
    ``||e^{F tau} - I|| <= e^{||F|| delta} - 1``, so
    ``g(s) <= g(s_i) + ||Y_q|| (e^{||F|| delta} - 1) ||e^{F s_i} T Y_p^{-1}||`` (docs/periodic_sampling.md §3.3).

    Parameters
    ----------
    lm_p : LoopMatrices
        Mode before the switch.
    X_p, X_q : ndarray
        Lyapunov matrices of the modes before and after the switch.
    a : float
        Rate used in the clock factor ``e^{-a s}`` of ``V_p``.
    h : float
        Sampling period (the clock ranges over [0, h]).
    n_grid : int
        Number of cells.
    E_grid : ndarray, optional
        Precomputed :func:`expm_grid` ``(lm_p.F, h, n_grid)``.

    Returns
    -------
    mu_upper : float
        Sound bound over the whole interval (inflated by 1e-9).
    mu_grid : float
        Largest grid value (a lower bound of the sup).
    """
    Yp, Yq = _chol_upper(X_p), _chol_upper(X_q)
    if Yp is None or Yq is None:
        return float("inf"), float("inf")
    if E_grid is None:
        E_grid = expm_grid(lm_p.F, h, n_grid)
    n_grid = E_grid.shape[0] - 1
    delta = h / n_grid
    Ypi = sla.solve_triangular(Yp, np.eye(Yp.shape[0]), lower=False)
    lip = math.expm1(float(np.linalg.norm(lm_p.F, 2)) * delta) * float(np.linalg.norm(Yq, 2))
    ETY = E_grid @ (lm_p.T @ Ypi)                      # (n+1, N, 2n)
    G = (Yq @ lm_p.S) @ ETY                            # (n+1, 2n, 2n) = Y_q Phi_p(s_i) Y_p^{-1}
    g = np.linalg.svd(G, compute_uv=False)[:, 0]
    nE = np.linalg.svd(ETY, compute_uv=False)[:, 0]
    s = np.arange(n_grid + 1) * delta
    mu_grid = float(np.max(np.exp(a * s) * g * g))
    gb = g[:-1] + lip * nE[:-1]
    mu_up = float(np.max(np.exp(a * (s[:-1] + delta)) * gb * gb))
    return mu_up * _GAIN_INFLATE, mu_grid


def sup_state_gain(lm_p: LoopMatrices, X_p: FloatArray, a: float, h: float,
                   E_grid: FloatArray) -> float:
    """Sound bound of ``c_p = sup_{s in [0,h]} e^{a s} ||e^{F s} T Y_p^{-1}||^2``.

    Gives ``|xi|^2 <= c_p V_p(xi, s)`` on the reachable set ``xi = e^{F s} T w0`` (docs/periodic_sampling.md §3.5).
    On a cell, ``||e^{F (s_i + tau)} M|| <= e^{||F|| delta} ||e^{F s_i} M||``.
    """
    Yp = _chol_upper(X_p)
    if Yp is None:
        return float("inf")
    n_grid = E_grid.shape[0] - 1
    delta = h / n_grid
    Ypi = sla.solve_triangular(Yp, np.eye(Yp.shape[0]), lower=False)
    nE = np.linalg.svd(E_grid @ (lm_p.T @ Ypi), compute_uv=False)[:, 0]
    s = np.arange(n_grid + 1) * delta
    grow = math.exp(float(np.linalg.norm(lm_p.F, 2)) * delta)
    return float(np.max(np.exp(a * (s[:-1] + delta)) * (grow * nE[:-1]) ** 2)) * _GAIN_INFLATE


def _as_modes(modes: Sequence[Mode | dict[str, Any]]) -> list[Mode]:
    out: list[Mode] = []
    for m in modes:
        if isinstance(m, Mode):
            out.append(m)
        else:
            out.append(Mode.make(m["A"], m["B"], m["C"], m["K"], m["L"], str(m.get("name", ""))))
    return out


def certify_periodic(modes: Sequence[Mode | dict[str, Any]], h: float, *, n_lmi: int = 12,
                     n_verify: int = 4000, golden_iters: int = 10, ln_mu_tol: float = 2e-3,
                     n_candidates: int = 3) -> PeriodicCertificate:
    """Certify the switched loop with both channels sampled every ``h`` (clock restarted at switches).

    Searches a common rate ``a = f a_max`` (``a_max = -2 ln max_p rho(Phi_p(h)) / h``) by golden
    section on ``f`` and, for each ``a``, the smallest feasible jump gain ``mu`` by bisection on
    ``ln mu``. The search ranks candidates by the solver-side value ``ln(mu)/a``; the best
    ``n_candidates`` are then re-verified from their X's alone (``rho_p`` by a generalised eigenvalue,
    ``mu`` by the sound sup bound of :func:`sup_jump_gain`), and only verified numbers are reported.
    For one mode only the rate is maximised (bisection on ``f``) and the bound is 0.

    Parameters
    ----------
    modes : sequence of Mode or dict
        Modes sharing dimensions (dicts with keys A, B, C, K, L[, name]).
    h : float
        Sampling period.
    n_lmi : int
        Number of clock points ``s_i`` (uniform on [0, h], both ends) where the jump LMI is imposed.
    n_verify : int
        Cells of the sound verification of the sup over ``s``.
    golden_iters : int
        Golden-section steps on ``f`` (one-mode case: bisection steps).
    ln_mu_tol : float
        Bisection tolerance on ``ln mu``.
    n_candidates : int
        How many of the best search points are verified.

    Returns
    -------
    PeriodicCertificate
    """
    t0 = time.perf_counter()
    ms = _as_modes(modes)
    if len({(m.A.shape, m.B.shape, m.C.shape) for m in ms}) != 1:
        raise ValueError("modes must share dimensions")
    lms = [loop_matrices(m.A, m.B, m.C, m.K, m.L) for m in ms]
    Phis = [reduced_monodromy(lm, h) for lm in lms]
    srs = [spectral_radius(P) for P in Phis]
    res = PeriodicCertificate(ok=False, h=h)
    if max(srs) >= 1.0:
        res.reason = f"spectral radius {max(srs):.6g} >= 1 at h = {h:.6g}: not stable"
        res.seconds = time.perf_counter() - t0
        return res
    P = len(ms)
    a_max = -2.0 * math.log(max(srs)) / h
    s_lmi = np.linspace(0.0, h, n_lmi)
    Phis_grid = [[reduced_monodromy(lm, float(s)) for s in s_lmi] for lm in lms]
    lmi = _JointLMI(Phis, Phis_grid)
    E_grids = [expm_grid(lm.F, h, n_verify) for lm in lms]

    def state_gain(Xs: list[FloatArray], a_v: float) -> float:
        c_bar = max(sup_state_gain(lms[p], Xs[p], a_v, h, E_grids[p]) for p in range(P))
        y2 = max(float(np.linalg.eigvalsh(X)[-1]) for X in Xs) * _GAIN_INFLATE
        return c_bar * y2

    def verify(Xs: list[FloatArray]) -> tuple[float, float, float, float, list[float]]:
        """(bound, a, mu, mu_grid, rhos) computed from the X's alone."""
        rhos = [verified_rho(Phis[p], Xs[p]) for p in range(P)]
        if max(rhos) >= 1.0:
            return float("inf"), 0.0, float("inf"), float("inf"), rhos
        a_v = -2.0 * math.log(max(rhos)) / h * _RATE_DEFLATE
        if P == 1:
            return 0.0, a_v, 1.0, 1.0, rhos
        mu_v, mu_g = 0.0, 0.0
        for p in range(P):
            for q in range(P):
                if p != q:
                    up, gr = sup_jump_gain(lms[p], Xs[p], Xs[q], a_v, h, n_verify, E_grids[p])
                    mu_v, mu_g = max(mu_v, up), max(mu_g, gr)
        return max(0.0, math.log(mu_v)) / a_v, a_v, mu_v, mu_g, rhos

    cands: list[tuple[float, list[FloatArray]]] = []  # (solver-side key, X's)
    ln_mus: dict[float, float] = {}  # the smallest feasible ln(mu) per rate fraction searched

    def solve_at(f: float) -> float:
        """Smallest feasible ln(mu) at rate f*a_max (bisection); returns ln(mu)/a (inf if none)."""
        a = f * a_max
        rho2 = math.exp(-a * h)
        c = np.exp(a * s_lmi)
        if P == 1:
            Xs = lmi.feasible(rho2, 1.0, c)
            if Xs is None:
                return float("inf")
            cands.append((-a, Xs))
            return -a
        # bracket: grow the top until feasible (mu < 1 is allowed, so the bottom starts below 0)
        hi = 2.0
        Xs_hi = lmi.feasible(rho2, math.exp(hi), c)
        while Xs_hi is None and hi < 40.0:
            hi *= 2.0
            Xs_hi = lmi.feasible(rho2, math.exp(hi), c)
        if Xs_hi is None:
            return float("inf")
        # the bisection on ln(mu) over (-1, hi] to ln_mu_tol, as the smallest feasible index of its grid (index 0,
        # -1, is never solved; the top is the feasible hi), searched from the answer interpolated at the rates
        # already done: the same grid point as the plain bisection when feasibility is monotone in mu (a larger
        # mu only relaxes the switch condition), in fewer solves (certgen.design.min_bound.first_feasible_index)
        steps, width = 0, hi + 1.0
        while width > ln_mu_tol:
            width *= 0.5
            steps += 1
        grid = BisectionGrid(-1.0, hi, steps)
        sols: dict[int, list[FloatArray] | None] = {grid.top: Xs_hi}

        def ok(j: int) -> bool:
            if j not in sols:
                sols[j] = lmi.feasible(rho2, math.exp(grid.value(j)), c)
            return sols[j] is not None

        guess = None
        if len(ln_mus) >= 2:
            est = predict_index({f0: round((v + 1.0) / (hi + 1.0) * grid.top) for f0, v in ln_mus.items()}, f,
                                grid.top)
            guess = None if est is None else max(est, 1)
        j = first_feasible_index(ok, grid.top, guess, lowest=1)
        assert j is not None  # the top is feasible
        best = sols[j]
        assert best is not None
        ln_mus[f] = grid.value(j)
        key = max(grid.value(j), 0.0) / a
        cands.append((key, best))
        return key

    if P == 1:
        # largest feasible rate fraction (the LMI infimum of rho is the spectral radius itself)
        lo, hi = 0.0, 1.0
        for _ in range(golden_iters + 8):
            mid = 0.5 * (lo + hi)
            if math.isinf(solve_at(mid)):
                hi = mid
            else:
                lo = mid
    else:
        # golden section on f: ln(mu)/a is typically unimodal in f (not proven; every point is
        # sound once verified, the search only looks for a small one)
        g = (math.sqrt(5.0) - 1.0) / 2.0
        lo, hi = 0.02, 0.995
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = solve_at(x1), solve_at(x2)
        for _ in range(golden_iters):
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = solve_at(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = solve_at(x2)
    res.solves, res.solves_failed = lmi.solves, lmi.failed
    cands.sort(key=lambda kc: kc[0])
    best: tuple[float, float, float, float, list[float], list[FloatArray]] | None = None
    for _, Xs in cands[:n_candidates]:
        bound, a_v, mu_v, mu_g, rhos = verify(Xs)
        if not math.isfinite(bound):
            continue
        better = best is None or (bound < best[0] if P > 1 else a_v > best[1])
        if better:
            best = (bound, a_v, mu_v, mu_g, rhos, Xs)
    if best is not None:
        res.ok = True
        res.tau_a_bound, res.a, res.mu, res.mu_grid = best[0], best[1], best[2], best[3]
        res.rho, res.X = [float(r) for r in best[4]], best[5]
        res.state_gain = state_gain(best[5], best[1])
    else:
        res.reason = "no LMI solution verified"
    res.seconds = time.perf_counter() - t0
    return res


@dataclass
class BestPeriod:
    """Result of :func:`best_certified_period`.

    Attributes
    ----------
    h : float
        Largest certified period found (0 if none).
    certificate : PeriodicCertificate or None
        The certificate at ``h``.
    h_star : list of float
        Per-mode ``h*`` (search ceiling is their minimum).
    tried : list of tuple
        ``(h, ok, tau_a_bound)`` for every certification attempted.
    solves : int
        Total SDP solves; ``seconds`` the wall time.
    """

    h: float
    certificate: PeriodicCertificate | None
    h_star: list[float]
    tried: list[tuple[float, bool, float]]
    solves: int
    seconds: float


def best_certified_period(modes: Sequence[Mode | dict[str, Any]], tau_a_max: float | None = None,
                          *, n_scan: int = 12, rel_tol: float = 2e-3,
                          **certify_kw: Any) -> BestPeriod:
    """Largest ``h`` (found by search) that :func:`certify_periodic` certifies.

    The ceiling is ``min_p h*_p``: periods beyond the first loss of stability of some mode are never
    returned, even if ``rho`` dips below 1 again. A scan at ``h = (k / n_scan) h*`` is followed by
    bisection between the largest passing scan point and the next one, to relative tolerance
    ``rel_tol``. The predicate is "certified and ``tau_a_bound <= tau_a_max``" (just "certified" when
    ``tau_a_max`` is None). The returned ``h`` is always one that passed; the predicate is not proven
    monotone in ``h``, so a larger passing ``h`` could exist between scan points.
    """
    t0 = time.perf_counter()
    ms = _as_modes(modes)
    hs = [hstar(m.A, m.B, m.C, m.K, m.L)[0] for m in ms]
    ceil = min(hs)
    tried: list[tuple[float, bool, float]] = []
    solves = 0
    best_h, best_c = 0.0, None

    def passes(h: float) -> tuple[bool, PeriodicCertificate]:
        nonlocal solves
        c = certify_periodic(ms, h, **certify_kw)
        solves += c.solves
        ok = c.ok and (tau_a_max is None or c.tau_a_bound <= tau_a_max)
        tried.append((h, c.ok, c.tau_a_bound))
        return ok, c

    if ceil <= 0.0:
        return BestPeriod(0.0, None, hs, tried, 0, time.perf_counter() - t0)
    # scan from the top when unconstrained (certifiable == stable there, and the top is the answer),
    # from the bottom otherwise
    grid = [ceil * k / n_scan for k in range(1, n_scan + 1)]
    lo_h, hi_h = 0.0, None
    for k, h in enumerate(grid):
        h_try = h if k < n_scan - 1 else ceil * (1.0 - rel_tol / 4)
        ok, c = passes(h_try)
        if ok:
            best_h, best_c = h_try, c
            lo_h = h_try
            hi_h = grid[k + 1] if k + 1 < n_scan else None
        elif tau_a_max is not None and best_c is not None:
            # bound grows as h -> h*; keep scanning anyway (non-monotone possible) but note the bracket
            continue
    if best_c is not None and hi_h is not None:
        # bracket [lo_h, hi_h) with hi_h the next (failing) scan point
        hi = hi_h
        lo = lo_h
        while (hi - lo) > rel_tol * hi:
            mid = 0.5 * (lo + hi)
            ok, c = passes(mid)
            if ok:
                lo, best_h, best_c = mid, mid, c
            else:
                hi = mid
    return BestPeriod(best_h, best_c, hs, tried, solves, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------------
# 3. Simulation (independent of the monodromy: integrates the raw plant/observer ODEs)
# ---------------------------------------------------------------------------------------------------


def simulate_periodic(mode_seq: Sequence[tuple[Mode, float]], h: float, x0: npt.ArrayLike,
                      z0: npt.ArrayLike, *, rtol: float = 1e-10, atol: float = 1e-12
                      ) -> tuple[FloatArray, FloatArray]:
    """Integrate the sampled loop with scipy for a given switching sequence.

    Parameters
    ----------
    mode_seq : sequence of (Mode, duration)
        Modes in order with their dwell times; at each switch both channels are resampled and the
        sampling clock restarts.
    h : float
        Sampling period.
    x0, z0 : array_like
        Initial plant and observer states (channels sampled at t = 0).

    Returns
    -------
    t : ndarray
        Sample / switch instants (and the final time).
    w : ndarray
        ``(x, z)`` at those instants, one row each.
    """
    from scipy.integrate import solve_ivp

    x = np.asarray(x0, dtype=float).copy()
    z = np.asarray(z0, dtype=float).copy()
    n = x.size
    ts, ws = [0.0], [np.concatenate([x, z])]
    t = 0.0
    for m, dur in mode_seq:
        t_end = t + dur
        while t < t_end - 1e-12:
            yd = m.C @ x
            ud = -m.K @ z  # z_d := z(t_k)
            step = min(h, t_end - t)

            def rhs(_t: float, w: FloatArray, yd: FloatArray = yd, ud: FloatArray = ud,
                    m: Mode = m) -> FloatArray:
                xx, zz = w[:n], w[n:]
                dx = m.A @ xx + m.B @ ud
                dz = m.A @ zz + m.B @ ud + m.L @ (yd - m.C @ zz)
                return np.concatenate([dx, dz])

            sol = solve_ivp(rhs, (0.0, step), np.concatenate([x, z]), method="DOP853", rtol=rtol,
                            atol=atol)
            w = sol.y[:, -1]
            x, z = w[:n].copy(), w[n:].copy()
            t += step
            ts.append(t)
            ws.append(w.copy())
    return np.asarray(ts), np.asarray(ws)
