"""Bounds stage: Prop. 2 constants, the jump gain chi_bar and the ADT bound, against hand derivations.

Scalar modes (n_c = n_o = n_d = 1), x' = a x + b e, e' = f e + g d, objective ``lyapunov`` (Q = 1):

* 2 a P_c = -1 and 2 f P_o = -1, so P_c = -1/(2a), P_o = -1/(2f);
* V_o' = -e^2 + 2 P_o g e d <= -e^2/2 + 2 (P_o g)^2 d^2 (Young), and e^2 = V_o / P_o, so
  a_o = 1/(2 P_o) and gamma_o = 2 (P_o g)^2;
* V_c' = -x^2 + 2 P_c b x e <= -x^2/2 + 2 (P_c b)^2 e^2, with e^2 = V_o / P_o, so
  a_c = 1/(2 P_c) and gamma_c = 2 (P_c b)^2 / P_o;
* nu_bar = gamma_c / a_o (eq. defbarnu), weight = 4 nu_bar, a_p = min(a_c, a_o (1 - 1/4)),
  gamma_p = weight gamma_o.

With M_p = diag(P_c,p, w_p P_o,p) and identity jumps, sup V_q / V_p is the top generalised eigenvalue of
(M_q, M_p), which for diagonal matrices is the larger diagonal ratio, and Corollary 1 gives
tau_a > ln(chi) / a, a = min_p a_p. With z+ = J z + E d and epsilon (Theorem 1),
V_q(z+) <= (1 + eps) z'J'M_q J z + (1 + 1/eps) d'E'M_q E d; the hybrid bound adds Theorem 1's own
(1 + eps) factor: zeta* = ln((1 + eps) chi_bar) / a.

Every constant is compared with a relative tolerance of 1e-6 (bounds.py applies a relative SAFETY of
1e-9, which must also push each constant in the safe direction: rates down, gains up).
"""

from __future__ import annotations

import math
from itertools import permutations

import numpy as np
import pytest

from certgen.bounds.cascade import ModeGains, SwitchBound, mode_gains, switch_bound
from certgen.design.lyapunov import solve_lyapunov
from certgen.model.core import CascadeMode, Jump, Model

REL = 1e-6


def scalar_mode(name: str, a: float, b: float, f: float, g: float) -> CascadeMode:
    return CascadeMode(name, np.array([[a]]), np.array([[b]]), np.array([[f]]), np.array([[g]]))


def make_model(modes: list[CascadeMode], J: np.ndarray | None = None, E: np.ndarray | None = None) -> Model:
    """A cascade model with the same jump map (identity by default) for every ordered pair p != q."""
    nc, no, nd = modes[0].A.shape[0], modes[0].F.shape[0], modes[0].G.shape[1]
    J = np.eye(nc + no) if J is None else J
    E = np.zeros((nc + no, nd)) if E is None else E
    jumps = {(p.name, q.name): Jump(J, E) for p, q in permutations(modes, 2)}
    return Model("cascade", "test", nc, no, nd, tuple(modes), (), jumps)


def gains_for(model: Model, objective: str = "lyapunov") -> list[ModeGains]:
    return [mode_gains(m, solve_lyapunov(m.F, objective), solve_lyapunov(m.A, objective))
            for m in model.modes]


def hand_gains(a: float, b: float, f: float, g: float) -> dict[str, float]:
    """The scalar closed forms of the module docstring."""
    Pc, Po = -1 / (2 * a), -1 / (2 * f)
    a_o, gamma_o = 1 / (2 * Po), 2 * (Po * g) ** 2
    a_c, gamma_c = 1 / (2 * Pc), 2 * (Pc * b) ** 2 / Po
    nu_bar = gamma_c / a_o
    weight = 4 * nu_bar
    return {"P_c": Pc, "P_o": Po, "a_o": a_o, "gamma_o": gamma_o, "a_c": a_c, "gamma_c": gamma_c,
            "nu_bar": nu_bar, "weight": weight, "a_p": min(a_c, 0.75 * a_o), "gamma_p": weight * gamma_o}


SCALAR_MODES = [
    (-1.0, 1.0, -2.0, 1.0),
    (-0.3, 2.5, -5.0, 0.2),
    (-4.0, -0.7, -0.5, 3.0),
    (-1e-2, 1e-1, -10.0, 1.0),
]


@pytest.mark.parametrize("abfg", SCALAR_MODES)
def test_scalar_mode_gains_closed_form(abfg: tuple[float, float, float, float]) -> None:
    a, b, f, g = abfg
    mode = scalar_mode("m", a, b, f, g)
    got = mode_gains(mode, solve_lyapunov(mode.F, "lyapunov"), solve_lyapunov(mode.A, "lyapunov"))
    want = hand_gains(a, b, f, g)
    assert float(got.P_c[0, 0]) == pytest.approx(want["P_c"], rel=REL)
    assert float(got.P_o[0, 0]) == pytest.approx(want["P_o"], rel=REL)
    assert float(got.lyap_c.Q[0, 0]) == pytest.approx(1.0, rel=REL)
    assert float(got.lyap_o.Q[0, 0]) == pytest.approx(1.0, rel=REL)
    for key in ("a_o", "gamma_o", "a_c", "gamma_c", "nu_bar", "weight", "a_p", "gamma_p"):
        assert getattr(got, key) == pytest.approx(want[key], rel=REL), key
    # SAFETY must make every rate smaller and every gain larger than the exact value
    for rate in ("a_o", "a_c", "a_p"):
        assert getattr(got, rate) < want[rate], rate
    for gain in ("gamma_o", "gamma_c", "gamma_p"):
        assert getattr(got, gain) > want[gain], gain


def test_scalar_mode_without_coupling_has_a_positive_weight() -> None:
    # b = 0: nu_bar = 0, and any weight > 0 gives a_p = min(a_c, a_o (1 - 0)) = min(a_c, a_o)
    a, f = -0.5, -3.0
    mode = scalar_mode("m", a, 0.0, f, 1.0)
    got = mode_gains(mode, solve_lyapunov(mode.F, "lyapunov"), solve_lyapunov(mode.A, "lyapunov"))
    assert got.nu_bar == 0.0
    assert got.weight > 0
    assert got.a_p == pytest.approx(min(-a, -f), rel=REL)


@pytest.mark.parametrize("factor", [1.01, 2.0, 4.0, 50.0])
def test_given_weight_above_nu_bar(factor: float) -> None:
    a, b, f, g = SCALAR_MODES[1]
    mode = scalar_mode("m", a, b, f, g)
    want = hand_gains(a, b, f, g)
    w = factor * want["nu_bar"]
    got = mode_gains(mode, solve_lyapunov(mode.F, "lyapunov"), solve_lyapunov(mode.A, "lyapunov"), weight=w)
    assert got.weight == w
    assert got.a_p == pytest.approx(min(want["a_c"], want["a_o"] * (1 - 1 / factor)), rel=REL)
    assert got.gamma_p == pytest.approx(w * want["gamma_o"], rel=REL)


@pytest.mark.parametrize("factor", [0.5, 1.0])
def test_weight_not_above_nu_bar_gives_no_rate(factor: float) -> None:
    a, b, f, g = SCALAR_MODES[0]
    mode = scalar_mode("m", a, b, f, g)
    lo, lc = solve_lyapunov(mode.F, "lyapunov"), solve_lyapunov(mode.A, "lyapunov")
    nu_bar = mode_gains(mode, lo, lc).nu_bar
    got = mode_gains(mode, lo, lc, weight=factor * nu_bar)
    assert got.nu_bar == nu_bar
    assert not got.a_p > 0  # V_p' <= -a_p V_p fails for weight <= nu_bar: no rate may be claimed


def hand_chi_two_scalar(m1: tuple[float, ...], m2: tuple[float, ...], jc: float = 1.0,
                        jo: float = 1.0) -> float:
    """max over p != q of max(jc^2 P_c,q / P_c,p, jo^2 w_q P_o,q / (w_p P_o,p)) (diagonal jump maps)."""
    h = [hand_gains(*m1), hand_gains(*m2)]
    out = 0.0
    for p, q in ((0, 1), (1, 0)):
        out = max(out, jc**2 * h[q]["P_c"] / h[p]["P_c"],
                  jo**2 * h[q]["weight"] * h[q]["P_o"] / (h[p]["weight"] * h[p]["P_o"]))
    return out


@pytest.mark.parametrize(("i", "j"), [(0, 1), (0, 2), (1, 3), (2, 3)])
def test_two_scalar_modes_identity_jumps(i: int, j: int) -> None:
    m1, m2 = SCALAR_MODES[i], SCALAR_MODES[j]
    model = make_model([scalar_mode("p", *m1), scalar_mode("q", *m2)])
    sb = switch_bound(model, gains_for(model), None)
    chi = hand_chi_two_scalar(m1, m2)
    a = min(hand_gains(*m1)["a_p"], hand_gains(*m2)["a_p"])
    assert sb.chi_exact == pytest.approx(chi, rel=REL)
    assert sb.chi_defchibar == pytest.approx(chi, rel=REL)  # diagonal M: (defchibar) is exact
    assert sb.chi_bar == pytest.approx(chi, rel=REL)
    assert sb.chi_bar >= chi  # never below the true supremum
    assert sb.a == pytest.approx(a, rel=REL)
    assert sb.a_mode == ("p" if hand_gains(*m1)["a_p"] <= hand_gains(*m2)["a_p"] else "q")
    assert sb.rho == 0.0 and sb.epsilon is None
    assert sb.tau_a_bound is not None
    want = math.log(chi) / a if chi > 1 else 0.0
    assert sb.tau_a_bound == pytest.approx(want, rel=REL, abs=1e-12)
    assert sb.tau_a_bound >= want


def test_single_mode_has_no_switch() -> None:
    model = make_model([scalar_mode("only", *SCALAR_MODES[0])])
    assert model.jumps == {}
    sb = switch_bound(model, gains_for(model), None)
    assert sb.chi_bar == 1.0
    assert sb.tau_a_bound == 0.0
    assert sb.pairs == ()


@pytest.mark.parametrize("objective", ["lyapunov", "max-decay"])
def test_two_identical_modes_have_chi_one(objective: str) -> None:
    rng = np.random.default_rng(7)
    A = rng.standard_normal((2, 2)) - 3 * np.eye(2)
    F = rng.standard_normal((2, 2)) - 3 * np.eye(2)
    B, G = rng.standard_normal((2, 2)), rng.standard_normal((2, 1))
    twin = CascadeMode("v", A.copy(), B.copy(), F.copy(), G.copy())
    model = make_model([CascadeMode("u", A, B, F, G), twin])
    sb = switch_bound(model, gains_for(model, objective), None)
    assert sb.chi_exact == pytest.approx(1.0, abs=1e-8)
    assert sb.chi_bar == pytest.approx(1.0, abs=1e-8)
    assert sb.tau_a_bound == pytest.approx(0.0, abs=1e-6)


def _top_gen_eig_2x2(N: np.ndarray, M_diag: np.ndarray) -> float:
    """Largest eigenvalue of D^{-1/2} N D^{-1/2} (2 x 2 symmetric) by the trace/determinant formula."""
    s = 1 / np.sqrt(M_diag)
    K = N * np.outer(s, s)
    half_tr = 0.5 * (K[0, 0] + K[1, 1])
    det = K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]
    return float(half_tr + math.sqrt(max(half_tr**2 - det, 0.0)))


@pytest.mark.parametrize("eps", [0.05, 0.5, 2.0])
@pytest.mark.parametrize(("jcx", "jce", "jo", "jd"), [(0.9, 0.0, 0.5, 0.5), (1.2, 0.3, 0.8, -1.0)])
def test_jumps_carrying_d_theorem_1(eps: float, jcx: float, jce: float, jo: float, jd: float) -> None:
    m1, m2 = SCALAR_MODES[0], SCALAR_MODES[1]
    J = np.array([[jcx, jce], [0.0, jo]])
    E = np.array([[0.0], [jd]])
    model = make_model([scalar_mode("p", *m1), scalar_mode("q", *m2)], J, E)
    assert model.jumps_carry_d
    sb = switch_bound(model, gains_for(model), eps)
    h = [hand_gains(*m1), hand_gains(*m2)]
    Md = [np.array([hk["P_c"], hk["weight"] * hk["P_o"]]) for hk in h]
    chi_exact, rho = 0.0, 0.0
    for p, q in ((0, 1), (1, 0)):
        N = J.T @ np.diag(Md[q]) @ J
        chi_exact = max(chi_exact, _top_gen_eig_2x2(N, Md[p]))
        rho = max(rho, (1 + 1 / eps) * Md[q][1] * jd**2)  # E'M_q E = w_q P_o,q jd^2
    if jce == 0.0:  # diagonal J: the larger of the two diagonal ratios
        assert chi_exact == pytest.approx(hand_chi_two_scalar(m1, m2, jcx, jo), rel=1e-12)
    a = min(h[0]["a_p"], h[1]["a_p"])
    assert sb.epsilon == eps
    assert sb.chi_defchibar is None  # (defchibar) assumes identity jumps
    assert sb.chi_exact == pytest.approx(chi_exact, rel=REL)
    assert sb.chi_bar == pytest.approx((1 + eps) * chi_exact, rel=REL)
    assert sb.rho == pytest.approx(rho, rel=REL)
    assert sb.rho >= rho
    # phi(s) = s^2 lets Theorem 1's own split take any eps' > 0: one (1 + eps) factor, from Young's
    # split of the d term of the jump (docs/derivations.md §3)
    want = math.log((1 + eps) * chi_exact) / a if (1 + eps) * chi_exact > 1 else 0.0
    assert sb.tau_a_bound == pytest.approx(want, rel=REL, abs=1e-12)


def test_jumps_with_d_need_epsilon() -> None:
    from certgen.errors import NumericalError

    model = make_model([scalar_mode("p", *SCALAR_MODES[0]), scalar_mode("q", *SCALAR_MODES[1])],
                       np.eye(2), np.array([[0.0], [1.0]]))
    with pytest.raises(NumericalError):
        switch_bound(model, gains_for(model), None)


def _chol_top_gen_eig(N: np.ndarray, M: np.ndarray) -> float:
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    K = Li @ N @ Li.T
    return float(np.linalg.eigvalsh(0.5 * (K + K.T)).max())


def _random_two_mode(seed: int, nc: int = 2, no: int = 2, nd: int = 1) -> Model:
    rng = np.random.default_rng(seed)
    modes = []
    for name in ("p", "q"):
        A = rng.standard_normal((nc, nc))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.2, 2.0)) * np.eye(nc)
        F = rng.standard_normal((no, no))
        F -= (np.max(np.linalg.eigvals(F).real) + rng.uniform(0.2, 2.0)) * np.eye(no)
        modes.append(CascadeMode(name, A, rng.standard_normal((nc, no)), F, rng.standard_normal((no, nd))))
    return make_model(modes)


def _block(g: ModeGains) -> np.ndarray:
    nc, no = g.P_c.shape[0], g.P_o.shape[0]
    M = np.zeros((nc + no, nc + no))
    M[:nc, :nc] = g.P_c
    M[nc:, nc:] = g.weight * g.P_o
    return M


def _check_psd(M: np.ndarray) -> None:
    lam = np.linalg.eigvalsh(0.5 * (M + M.T)).min()
    assert lam >= -1e-12 * max(1.0, np.linalg.norm(M, 2)), lam


@pytest.mark.parametrize("objective", ["lyapunov", "max-decay"])
@pytest.mark.parametrize("seed", range(8))
def test_random_two_mode_chi_exact_below_defchibar(seed: int, objective: str) -> None:
    model = _random_two_mode(seed)
    gains = gains_for(model, objective)
    sb = switch_bound(model, gains, None)
    by = {g.name: g for g in gains}
    chi_def, chi_ex = 0.0, 0.0
    for p, q in (("p", "q"), ("q", "p")):
        gp, gq = by[p], by[q]
        ep_o, eq_o = np.linalg.eigvalsh(gp.P_o), np.linalg.eigvalsh(gq.P_o)
        ep_c, eq_c = np.linalg.eigvalsh(gp.P_c), np.linalg.eigvalsh(gq.P_c)
        # eq. (defchibar) over p != q (erratum), with weight ratio w_q / w_p = nu_bar_q / nu_bar_p
        chi_def = max(chi_def, gq.weight * eq_o.max() / (gp.weight * ep_o.min()), eq_c.max() / ep_c.min())
        chi_ex = max(chi_ex, _chol_top_gen_eig(_block(gq), _block(gp)))
    assert sb.chi_exact == pytest.approx(chi_ex, rel=REL)
    assert sb.chi_defchibar == pytest.approx(chi_def, rel=REL)
    assert chi_ex <= chi_def * (1 + 1e-12)
    assert sb.chi_exact <= sb.chi_defchibar
    assert sb.chi_bar == pytest.approx(min(chi_ex, chi_def), rel=REL)
    for (p, q), jump in model.jumps.items():
        _check_psd(sb.chi_bar * _block(by[p]) - jump.J.T @ _block(by[q]) @ jump.J)
    a = min(g.a_p for g in gains)
    assert sb.a == a
    assert sb.tau_a_bound == pytest.approx(max(0.0, math.log(sb.chi_bar) / a), rel=REL, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_random_jumps_with_d_satisfy_the_split_inequality(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    base = _random_two_mode(seed)
    J = np.eye(4) + 0.3 * rng.standard_normal((4, 4))
    J[2:, :2] = 0.0  # e+ depends on e and d only
    E = np.zeros((4, 1))
    E[2:, :] = rng.standard_normal((2, 1))
    model = make_model(list(base.modes), J, E)
    eps = 0.2
    gains = gains_for(model, "max-decay")
    sb: SwitchBound = switch_bound(model, gains, eps)
    by = {g.name: g for g in gains}
    for (p, q), jump in model.jumps.items():
        Mp, Mq = _block(by[p]), _block(by[q])
        JE = np.hstack([jump.J, jump.E])
        lhs = np.zeros((5, 5))
        lhs[:4, :4] = sb.chi_bar * Mp
        lhs[4:, 4:] = sb.rho * np.eye(1)
        _check_psd(lhs - JE.T @ Mq @ JE)
        ref = _chol_top_gen_eig(jump.J.T @ Mq @ jump.J, Mp)
        assert sb.chi_bar >= (1 + eps) * ref * (1 - 1e-12)
