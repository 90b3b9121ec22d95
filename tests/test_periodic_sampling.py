"""Tests for periodic_sampling.py. Tolerances are stated at each assertion."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
import scipy.linalg as sla

from certgen.bounds.periodic_sampling import (
    LoopMatrices,
    Mode,
    PeriodicCertificate,
    best_certified_period,
    certify_periodic,
    hstar,
    hstar_state_feedback,
    loop_matrices,
    monodromy,
    reduced_monodromy,
    simulate_periodic,
    spectral_radius,
)

FloatArray = npt.NDArray[np.float64]

TAB = Mode.make([[0, 1], [-2, 3]], [[0], [1]], [[1, 0]], [[-1, 4]], [[12], [54]], "tabuada")
# the paper pair of specs/zhang_tanwani_2019_linear.yaml (mode 2 linearised)
M1 = Mode.make([[0.5, -1], [0, 0.5]], [[0], [1]], [[1, 0]], [[-1.5, 2.5]], [[3.5], [-3]], "paper_mode1")
M2 = Mode.make([[0.25, 1], [1, 0]], [[0], [1]], [[1, 0]], [[3, 2]], [[2.25], [3]], "mode2_linearised")


def _hs(m: Mode) -> float:
    return hstar(m.A, m.B, m.C, m.K, m.L)[0]


@pytest.fixture(scope="module")
def pair_cert() -> PeriodicCertificate:
    return certify_periodic([M1, M2], 0.25)


# ----------------------------------------------------------------------------- model / monodromy


@pytest.mark.parametrize("m", [TAB, M1, M2])
def test_flow_matrix_matches_raw_equations(m: Mode) -> None:
    """F xi equals the plant / observer right-hand sides with held y_d, z_d (rel. 1e-12)."""
    rng = np.random.default_rng(0)
    lm = loop_matrices(m.A, m.B, m.C, m.K, m.L)
    n, p = m.A.shape[0], m.C.shape[0]
    x, z, yd, zd = rng.normal(size=n), rng.normal(size=n), rng.normal(size=p), rng.normal(size=n)
    ud = -m.K @ zd
    want = np.concatenate([m.A @ x + m.B @ ud, m.A @ z + m.B @ ud + m.L @ (yd - m.C @ z),
                           np.zeros(p), np.zeros(n)])
    got = lm.F @ np.concatenate([x, z, yd, zd])
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)
    assert np.allclose(lm.S @ lm.T, np.eye(2 * n))
    assert np.allclose(lm.R, lm.T @ lm.S)


@pytest.mark.parametrize("h", [0.01, 0.1, 0.3])
def test_full_and_reduced_monodromy_share_nonzero_spectrum(h: float) -> None:
    """R expm(Fh) has the spectrum of Phi(h) plus p+n zeros (|.| < 1e-10)."""
    m = M1
    M = monodromy(m.A, m.B, m.C, m.K, m.L, h)
    Phi = reduced_monodromy(loop_matrices(m.A, m.B, m.C, m.K, m.L), h)
    ev = np.sort_complex(np.linalg.eigvals(M))
    small = ev[np.abs(ev) < 1e-10]
    assert small.size == M.shape[0] - Phi.shape[0]
    big = np.sort(np.abs(ev[np.abs(ev) >= 1e-10]))
    assert np.allclose(big, np.sort(np.abs(np.linalg.eigvals(Phi))), rtol=1e-8)


def test_monodromy_matches_ode_simulation() -> None:
    """Phi(h)^k w0 equals scipy's integration of the raw loop at the samples (rel. 1e-7)."""
    h = 0.1
    lm = loop_matrices(TAB.A, TAB.B, TAB.C, TAB.K, TAB.L)
    Phi = reduced_monodromy(lm, h)
    w0 = np.array([1.0, -0.5, 0.3, 0.2])
    t, w = simulate_periodic([(TAB, 2.0)], h, w0[:2], w0[2:])
    wk = w0.copy()
    for k in range(1, len(t)):
        wk = Phi @ wk
        assert np.allclose(w[k], wk, rtol=1e-7, atol=1e-9 * np.abs(w0).max())


def test_small_h_rate_is_the_unsampled_abscissa() -> None:
    """(rho(Phi(h)) - 1)/h -> max Re eig(Acl) as h -> 0 (within 1% at h = 1e-5)."""
    for m in (TAB, M1, M2):
        lm = loop_matrices(m.A, m.B, m.C, m.K, m.L)
        alpha = float(np.max(np.linalg.eigvals(lm.Acl).real))
        h = 1e-5
        r = spectral_radius(reduced_monodromy(lm, h))
        assert r < 1.0
        assert abs((r - 1.0) / h - alpha) <= 0.01 * abs(alpha)


# ----------------------------------------------------------------------------- h*


def test_hstar_state_feedback_reference() -> None:
    """The same scan reproduces the known h* = 0.5948 s of the Tabuada state-feedback loop (1e-3)."""
    h, d = hstar_state_feedback([[0, 1], [-2, 3]], [[0], [1]], [[-1, 4]])
    assert abs(h - 0.5948) < 1e-3
    assert d["crossing_found"]


@pytest.mark.parametrize("m", [TAB, M1, M2])
def test_hstar_bracket_and_scan(m: Mode) -> None:
    """rho < 1 at h*, rho >= 1 at the bracket top, bracket <= tol; scan points re-checked stable."""
    h, d = hstar(m.A, m.B, m.C, m.K, m.L, dh=1e-3, tol=1e-10)
    lm = loop_matrices(m.A, m.B, m.C, m.K, m.L)
    lo, hi = d["bracket"]
    assert lo == h and hi - lo <= 1e-10
    assert spectral_radius(reduced_monodromy(lm, lo)) < 1.0
    assert spectral_radius(reduced_monodromy(lm, hi)) >= 1.0
    g_lo, g_hi = d["grid_bracket"]
    assert g_lo <= lo <= hi <= g_hi and abs(g_hi - g_lo - 1e-3) < 1e-12
    # every 7th scan point, with a direct expm: stable
    for k in range(1, d["n_scan_points"] + 1, 7):
        assert spectral_radius(reduced_monodromy(lm, k * 1e-3)) < 1.0
    # a finer scan (resolution 1e-4) finds the same first crossing up to 1e-3
    h_fine, _ = hstar(m.A, m.B, m.C, m.K, m.L, dh=1e-4, tol=1e-10)
    assert abs(h_fine - h) < 1e-3


def test_hstar_not_hurwitz_is_zero() -> None:
    """A controller that does not stabilise even without sampling gives h* = 0."""
    h, d = hstar([[0, 1], [-2, 3]], [[0], [1]], [[1, 0]], [[0, 0]], [[12], [54]])
    assert h == 0.0 and not d["acl_hurwitz"]


def test_simulation_converges_at_certified_h_and_diverges_above_hstar() -> None:
    """scipy simulation of the raw loop: |w| drops by 1e3 at the certified h, grows 10x at 1.02 h*."""
    hs = _hs(TAB)
    cert = certify_periodic([TAB], 0.95 * hs)
    assert cert.ok
    w0 = np.array([1.0, 0.0, 0.0, 0.0])
    T = 12.0 * math.log(10.0) / (cert.a / 2.0)  # V decays like e^{-a t}, |w| like e^{-a t / 2}
    _, w = simulate_periodic([(TAB, T)], cert.h, w0[:2], w0[2:])
    assert np.linalg.norm(w[-1]) < 1e-3
    _, w = simulate_periodic([(TAB, 300.0)], 1.02 * hs, w0[:2], w0[2:])
    assert np.linalg.norm(w[-1]) > 10.0


# ----------------------------------------------------------------------------- certificate


def test_single_mode_certificate_and_rate() -> None:
    """One mode: ok, bound 0, rate verified from X (1e-9), near the spectral-radius rate (1%)."""
    hs = _hs(TAB)
    for frac in (0.5, 0.9):
        h = frac * hs
        c = certify_periodic([TAB], h)
        assert c.ok and c.tau_a_bound == 0.0
        lm = loop_matrices(TAB.A, TAB.B, TAB.C, TAB.K, TAB.L)
        Phi = reduced_monodromy(lm, h)
        X = c.X[0]
        assert np.linalg.eigvalsh(X)[0] > 0
        lam = float(np.max(sla.eigvalsh(Phi.T @ X @ Phi, X)))
        assert lam <= math.exp(-c.a * h) * (1 + 1e-9)
        a_sr = -2.0 * math.log(spectral_radius(Phi)) / h
        assert c.a <= a_sr and c.a >= 0.99 * a_sr
    assert not certify_periodic([TAB], 1.01 * hs).ok


def test_pair_numbers_verified_from_X(pair_cert: PeriodicCertificate) -> None:
    """Recompute rho_p and the bound from the returned X's (rel. 1e-8)."""
    c = pair_cert
    assert c.ok
    h = c.h
    for m, X, r in zip((M1, M2), c.X, c.rho, strict=True):
        Phi = reduced_monodromy(loop_matrices(m.A, m.B, m.C, m.K, m.L), h)
        lam = float(np.max(sla.eigvalsh(Phi.T @ X @ Phi, X)))
        assert math.sqrt(lam) <= r and r < 1.0
        assert math.exp(-c.a * h / 2) >= math.sqrt(lam) * (1 - 1e-8)
    assert abs(c.tau_a_bound - math.log(c.mu) / c.a) <= 1e-8 * c.tau_a_bound


def test_sup_jump_gain_is_an_upper_bound(pair_cert: PeriodicCertificate) -> None:
    """mu >= the gain on an independent grid of 2501 clock values (grid offset from the module's,
    batched direct expm, generalised eigh), and mu is within 5% of it (tight enough to be useful)."""
    c = pair_cert
    lms = [loop_matrices(m.A, m.B, m.C, m.K, m.L) for m in (M1, M2)]
    worst = 0.0
    s_grid = np.linspace(0.0, c.h, 2501)
    for p, q in ((0, 1), (1, 0)):
        E = sla.expm(lms[p].F[None, :, :] * s_grid[:, None, None])
        for s, Es in zip(s_grid, E, strict=True):
            G = lms[p].S @ Es @ lms[p].T
            lam = float(np.max(sla.eigvalsh(G.T @ c.X[q] @ G, c.X[p])))
            worst = max(worst, math.exp(c.a * s) * lam)
    assert worst <= c.mu
    assert c.mu <= 1.05 * worst


def _exact_trajectory(seq: list[tuple[int, float]], h: float, w0: FloatArray, n_sub: int = 7
                      ) -> list[tuple[float, int, float, FloatArray, FloatArray]]:
    """Exact (expm) trajectory: list of (t, mode, clock s, xi, w at last sample), incl. inter-sample."""
    lms = [loop_matrices(m.A, m.B, m.C, m.K, m.L) for m in (M1, M2)]
    out = []
    t, w = 0.0, w0.copy()
    for p, dur in seq:
        lm = lms[p]
        t_end = t + dur
        while t < t_end - 1e-12:
            step = min(h, t_end - t)
            for s in np.linspace(0.0, step, n_sub):
                xi = sla.expm(lm.F * s) @ lm.T @ w
                out.append((t + s, p, float(s), xi, w.copy()))
            w = lm.S @ sla.expm(lm.F * step) @ lm.T @ w  # sample (or switch: same (x, z))
            t += step
    return out


def test_lyapunov_function_along_switched_trajectory(pair_cert: PeriodicCertificate) -> None:
    """Along an exact trajectory (random ADT-like switching, inter-sample points included):
    V_sigma(t) <= mu^N(t) e^{-a t} V(0) and |xi(t)|^2 <= state_gain mu^N(t) e^{-a t} |w0|^2
    (rel. 1e-9)."""
    c = pair_cert
    rng = np.random.default_rng(1)
    seq = [(k % 2, float(rng.uniform(0.05, 3.0))) for k in range(10)]
    w0 = rng.normal(size=4)
    traj = _exact_trajectory(seq, c.h, w0)
    Y = [sla.cholesky(X) for X in c.X]
    V0 = float(np.sum((Y[0] @ w0) ** 2))
    n_sw, prev_p = 0, 0
    for t, p, s, xi, wl in traj:
        if p != prev_p:
            n_sw += 1
            prev_p = p
        V = math.exp(-c.a * s) * float(np.sum((Y[p] @ wl) ** 2))
        env = c.mu ** n_sw * math.exp(-c.a * t)
        assert V <= env * V0 * (1 + 1e-9)
        assert float(xi @ xi) <= c.state_gain * env * float(w0 @ w0) * (1 + 1e-9)


def test_periodic_switching_above_bound_is_stable(pair_cert: PeriodicCertificate) -> None:
    """Cyclic switching M1 -> M2 -> M1 with dwell T > bound (ADT tau_a = T): the cycle monodromy
    has spectral radius < 1 for T on a grid in (bound, 3 bound]. This would refute the bound."""
    c = pair_cert
    lms = [loop_matrices(m.A, m.B, m.C, m.K, m.L) for m in (M1, M2)]

    def dwell_map(lm: LoopMatrices, T: float) -> FloatArray:
        k = int(math.floor(T / c.h))
        r = T - k * c.h
        Phi = reduced_monodromy(lm, c.h)
        return reduced_monodromy(lm, r) @ np.linalg.matrix_power(Phi, k)

    for T in np.linspace(c.tau_a_bound * 1.001, 3 * c.tau_a_bound, 40):
        W = dwell_map(lms[1], T) @ dwell_map(lms[0], T)
        assert spectral_radius(W) < 1.0


def test_simulated_switched_loop_converges_above_bound(pair_cert: PeriodicCertificate) -> None:
    """scipy simulation of the raw switched loop with dwell 1.2 x bound decays (|w| / 1e2)."""
    c = pair_cert
    T = 1.2 * c.tau_a_bound
    n = int(math.ceil(8 * math.log(10.0) / (c.a / 2 - math.log(c.mu) / (2 * T)) / T)) + 1
    seq = [((M1, M2)[k % 2], T) for k in range(n)]
    _, w = simulate_periodic(seq, c.h, [1.0, 1.0], [0.0, 0.0])
    assert np.linalg.norm(w[-1]) < 1e-2 * math.sqrt(2.0)


def test_unstable_period_not_certified() -> None:
    """h above min h*_p is refused with a reason."""
    c = certify_periodic([M1, M2], 1.01 * _hs(M2))
    assert not c.ok and "spectral radius" in c.reason


def test_best_certified_period_single_mode() -> None:
    """Best period of the one-mode Tabuada loop, coarse search (6 scan points, rel. tol 1e-2; the paper-pair
    search takes ~20 s and is left to docs/periodic_sampling.md): certifiable equals stable for one mode, so
    0.99 h* <= h <= h*, and the returned certificate re-verifies at h from its X (rel. 1e-9)."""
    b = best_certified_period([TAB], golden_iters=5, n_scan=6, rel_tol=1e-2)
    hs = _hs(TAB)
    assert b.h_star == [hs]
    c = b.certificate
    assert c is not None and c.ok and c.h == b.h and c.a > 0
    assert 0.99 * hs <= b.h <= hs
    assert all(h <= hs for h, _, _ in b.tried)
    Phi = reduced_monodromy(loop_matrices(TAB.A, TAB.B, TAB.C, TAB.K, TAB.L), b.h)
    assert np.linalg.eigvalsh(c.X[0])[0] > 0
    lam = float(np.max(sla.eigvalsh(Phi.T @ c.X[0] @ Phi, c.X[0])))
    assert lam <= math.exp(-c.a * b.h) * (1 + 1e-9)
