"""LMI stage: verified Lyapunov matrices for both objectives, checked by eigenvalues and known optima.

The optimum of the ``max-decay`` ratio r(P) = lambda_min(Q) / lambda_max(P), Q = -(A'P + PA), is
recomputed independently of certgen.design.lyapunov:

* Upper bound for every A: if A v = lambda v (v complex, |v| = 1), then
  v*Qv = -2 Re(lambda) v*Pv, so lambda_min(Q) <= -2 Re(lambda) lambda_max(P) and
  r(P) <= 2 alpha with alpha = -max Re eig(A).
* Normal A (A'A = AA'): P = I gives Q = -(A + A'), whose eigenvalues are -2 Re(lambda_i), so r(I) = 2 alpha
  attains the bound. A scalar a < 0 is the special case r = -2a.
* General 2 x 2 A: brute force over P = R(theta) diag(1, k) R(theta)' (r is homogeneous of degree 0
  in P, so lambda_max(P) = 1 loses nothing), a grid refined by Nelder-Mead.
* General n x n A: a different SDP, min lambda_max(P) s.t. A'P + PA <= -I, P >= 0 (no normalisation
  of A, no conditioning step); its optimum t* gives r* = 1 / t*.

The ``max-decay`` P itself is not unique (its conditioning step fixes lambda_min(P), not P), so under
rescaling of A only the scale-free quantities of P are compared; the ``lyapunov`` P is unique.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as so

from certgen.design.lyapunov import NotHurwitz, solve_lyapunov

OBJECTIVES = ("lyapunov", "max-decay")
#: the brief's guarantee for max-decay: within 3 % of the optimal ratio (the code backs off 2 %)
RATIO_TOL = 0.03


def random_hurwitz(n: int, seed: int, margin: float = 0.3) -> np.ndarray:
    """A random n x n matrix shifted so that its spectral abscissa is -margin."""
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((n, n))
    return R - (np.max(np.linalg.eigvals(R).real) + margin) * np.eye(n)


def random_normal_hurwitz(n: int, seed: int) -> np.ndarray:
    """U D U' with U orthogonal and D block diagonal: real eigenvalues and rotation-scaled 2 x 2 blocks."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    D = np.zeros((n, n))
    i = 0
    while i < n:
        sigma = -rng.uniform(0.2, 3.0)
        if i + 1 < n and rng.random() < 0.6:
            omega = rng.uniform(0.5, 4.0)
            D[i : i + 2, i : i + 2] = [[sigma, omega], [-omega, sigma]]
            i += 2
        else:
            D[i, i] = sigma
            i += 1
    return U @ D @ U.T


def decay_ratio(A: np.ndarray, P: np.ndarray) -> float:
    """lambda_min(Q) / lambda_max(P) with Q = -(A'P + PA), recomputed here."""
    Q = -(A.T @ P + P @ A)
    return float(np.linalg.eigvalsh(0.5 * (Q + Q.T)).min() / np.linalg.eigvalsh(P).max())


def alpha(A: np.ndarray) -> float:
    return float(-np.max(np.linalg.eigvals(A).real))


def brute_force_ratio_2x2(A: np.ndarray) -> float:
    """max over P = R(theta) diag(1, k) R(theta)' of the decay ratio (grid, then Nelder-Mead)."""

    def ratio(theta: float, logk: float) -> float:
        c, s = np.cos(theta), np.sin(theta)
        R = np.array([[c, -s], [s, c]])
        P = R @ np.diag([1.0, np.exp(logk)]) @ R.T
        return decay_ratio(A, P)

    # the whole grid at once: batched 2 x 2 eigenvalues (lambda_max(P) = 1 by construction)
    t, lk = np.meshgrid(np.linspace(0.0, np.pi, 181), np.linspace(-8.0, 0.0, 161), indexing="ij")
    c, s, k = np.cos(t).ravel(), np.sin(t).ravel(), np.exp(lk).ravel()
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    P = R @ (np.eye(2) * np.stack([np.ones_like(k), k], -1)[:, None, :]) @ np.swapaxes(R, -1, -2)
    Q = -(A.T @ P + P @ A)
    vals = np.linalg.eigvalsh(0.5 * (Q + np.swapaxes(Q, -1, -2)))[:, 0]
    i = int(np.argmax(vals))
    best = (float(vals[i]), float(t.ravel()[i]), float(lk.ravel()[i]))
    assert best[0] == pytest.approx(ratio(best[1], best[2]), rel=1e-9, abs=1e-15)
    res = so.minimize(lambda v: -ratio(v[0], min(v[1], 0.0)), x0=[best[1], best[2]], method="Nelder-Mead",
                      options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
    return max(best[0], -float(res.fun))


def sdp_ratio(A: np.ndarray) -> float:
    """1 / min{lambda_max(P) : A'P + PA <= -I, P >= 0}, a different formulation of the same optimum."""
    import cvxpy as cp

    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    prob = cp.Problem(cp.Minimize(t), [P >> 0, P << t * np.eye(n), A.T @ P + P @ A << -np.eye(n)])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL, prob.status
    # the solver's t is inexact: re-evaluate the ratio of the P it returned
    return decay_ratio(A, np.array(P.value))


@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("n", range(1, 7))
def test_solution_is_verified_by_eigenvalues(n: int, objective: str) -> None:
    A = random_hurwitz(n, seed=100 + n)
    sol = solve_lyapunov(A, objective)
    P = np.asarray(sol.P)
    assert P.shape == (n, n)
    np.testing.assert_array_equal(P, P.T)  # symmetrised exactly
    Q = -(A.T @ P + P @ A)
    # the reported Q is -(A'P + PA) of the reported P, to rounding
    np.testing.assert_allclose(sol.Q, 0.5 * (Q + Q.T), rtol=0, atol=1e-12 * np.abs(Q).max())
    eig_P = np.linalg.eigvalsh(P)
    eig_Q = np.linalg.eigvalsh(0.5 * (Q + Q.T))
    assert eig_P.min() > 0, eig_P
    assert eig_Q.min() > 0, eig_Q
    assert sol.min_eig_P == pytest.approx(eig_P.min(), rel=1e-9)
    assert sol.min_eig_Q == pytest.approx(eig_Q.min(), rel=1e-9, abs=1e-14 * np.abs(Q).max())


@pytest.mark.parametrize("n", range(1, 7))
def test_lyapunov_objective_solves_the_lyapunov_equation(n: int) -> None:
    A = random_hurwitz(n, seed=200 + n)
    P = np.asarray(solve_lyapunov(A, "lyapunov").P)
    residual = np.linalg.norm(A.T @ P + P @ A + np.eye(n), 2)
    # relative to the size of the terms that cancel; backward-stable solvers reach ~1e-15
    assert residual <= 1e-10 * max(1.0, 2 * np.linalg.norm(A, 2) * np.linalg.norm(P, 2))
    np.testing.assert_allclose(-(A.T @ P + P @ A), np.eye(n), atol=1e-9)


@pytest.mark.parametrize("a", [-1e-3, -0.5, -1.0, -7.0, -1e3])
def test_lyapunov_objective_scalar_closed_form(a: float) -> None:
    # 2 a P = -1
    sol = solve_lyapunov(np.array([[a]]), "lyapunov")
    assert float(sol.P[0, 0]) == pytest.approx(-1 / (2 * a), rel=1e-12)
    assert float(sol.Q[0, 0]) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("a", [-1e-3, -0.5, -1.0, -7.0, -1e3])
def test_max_decay_scalar_ratio_is_minus_2a(a: float) -> None:
    sol = solve_lyapunov(np.array([[a]]), "max-decay")
    r = decay_ratio(np.array([[a]]), np.asarray(sol.P))
    # for a scalar the ratio does not depend on P at all: exactly -2a
    assert r == pytest.approx(-2 * a, rel=1e-9)


@pytest.mark.parametrize("n", range(2, 7))
def test_max_decay_normal_matrix_attains_two_alpha(n: int) -> None:
    A = random_normal_hurwitz(n, seed=300 + n)
    np.testing.assert_allclose(A.T @ A, A @ A.T, atol=1e-10)
    opt = 2 * alpha(A)
    assert decay_ratio(A, np.eye(n)) == pytest.approx(opt, rel=1e-9)  # the derivation above
    r = decay_ratio(A, np.asarray(solve_lyapunov(A, "max-decay").P))
    assert r >= (1 - RATIO_TOL) * opt
    assert r <= opt * (1 + 1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_max_decay_2x2_matches_brute_force(seed: int) -> None:
    A = random_hurwitz(2, seed=400 + seed)
    brute = brute_force_ratio_2x2(A)
    r = decay_ratio(A, np.asarray(solve_lyapunov(A, "max-decay").P))
    assert brute <= 2 * alpha(A) * (1 + 1e-9)
    assert r >= (1 - RATIO_TOL) * brute
    assert r <= 2 * alpha(A) * (1 + 1e-9)


@pytest.mark.parametrize("n", range(1, 7))
def test_max_decay_general_matches_independent_sdp(n: int) -> None:
    A = random_hurwitz(n, seed=500 + n)
    ref = sdp_ratio(A)
    r = decay_ratio(A, np.asarray(solve_lyapunov(A, "max-decay").P))
    assert ref <= 2 * alpha(A) * (1 + 1e-6)
    assert r >= (1 - RATIO_TOL) * ref
    assert r <= 2 * alpha(A) * (1 + 1e-9)


@pytest.mark.parametrize("n", [2, 4])
def test_max_decay_is_not_worse_than_the_lyapunov_objective(n: int) -> None:
    A = random_hurwitz(n, seed=600 + n)
    r_lyap = decay_ratio(A, np.asarray(solve_lyapunov(A, "lyapunov").P))
    r_dec = decay_ratio(A, np.asarray(solve_lyapunov(A, "max-decay").P))
    assert r_dec >= (1 - RATIO_TOL) * r_lyap


@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize(
    "A",
    [
        np.array([[0.1]]),
        np.array([[0.0]]),
        np.array([[0.0, 1.0], [-1.0, 0.0]]),  # eigenvalues +-i: marginal, not Hurwitz
        np.array([[-1.0, 5.0], [0.0, 0.2]]),
        np.diag([-1.0, -2.0, 1e-9]),
    ],
    ids=["unstable-scalar", "zero", "center", "unstable-2x2", "tiny-positive"],
)
def test_non_hurwitz_raises(A: np.ndarray, objective: str) -> None:
    with pytest.raises(NotHurwitz) as info:
        solve_lyapunov(A, objective)
    got = np.sort_complex(np.asarray(info.value.eigenvalues))
    np.testing.assert_allclose(got, np.sort_complex(np.linalg.eigvals(A)), atol=1e-12)
    assert got.real.max() >= 0


@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("n", [1, 3, 5])
@pytest.mark.parametrize("factor", [1e5, 1e-5])
def test_badly_scaled_matrix_gives_the_same_P_up_to_scale(n: int, objective: str, factor: float) -> None:
    A = random_hurwitz(n, seed=700 + n)
    P1 = np.asarray(solve_lyapunov(A, objective).P)
    sol = solve_lyapunov(factor * A, objective)
    P2 = np.asarray(sol.P)
    assert sol.min_eig_P > 0 and sol.min_eig_Q > 0
    # the decay ratio is homogeneous of degree 1 in A, the condition number of P of degree 0
    assert decay_ratio(factor * A, P2) == pytest.approx(factor * decay_ratio(A, P1), rel=1e-6)
    assert np.linalg.cond(P2) == pytest.approx(np.linalg.cond(P1), rel=1e-6)
    if objective == "lyapunov":
        # A'P + PA = -I fixes P, scale included: P(cA) = P(A) / c
        np.testing.assert_allclose(P2 * factor, P1, rtol=1e-8, atol=1e-12 * np.abs(P1).max())
    else:
        # the solver sees A / ||A|| in both cases; P is optimal up to a face of ties (see module docstring)
        np.testing.assert_allclose(P2 / np.linalg.norm(P2, 2), P1 / np.linalg.norm(P1, 2), rtol=0, atol=1e-3)


@pytest.mark.parametrize("k", [10.0, 100.0])
def test_max_decay_non_normal_jordan_block(k: float) -> None:
    # A = -I + k N (N nilpotent): ||A|| / alpha ~ k, the optimal P has condition number ~ k^2
    A = np.array([[-1.0, k], [0.0, -1.0]])
    ref = brute_force_ratio_2x2(A)
    r = decay_ratio(A, np.asarray(solve_lyapunov(A, "max-decay").P))
    assert r >= (1 - RATIO_TOL) * ref
    assert r <= 2 * alpha(A) * (1 + 1e-9)


# Regression: the decay SDP on A / ||A|| fails here; max-decay must still reach the optimum.
@pytest.mark.parametrize("k", [2e3, 1e4])
def test_max_decay_strongly_non_normal_jordan_block(k: float) -> None:
    A = np.array([[-1.0, k], [0.0, -1.0]])
    ref = sdp_ratio(A)
    r = decay_ratio(A, np.asarray(solve_lyapunov(A, "max-decay").P))
    assert r >= (1 - RATIO_TOL) * ref
