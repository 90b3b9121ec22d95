"""Independent numeric confirmations of the steps derived in docs/derivations.md (section numbers cited).

Each test recomputes a derived inequality or closed form with numpy/scipy/sympy, outside the code path it
confirms, on random data from fixed seeds. Tolerances: pointwise inequalities are checked relative to the
size of the terms (1e-9 of |lhs| + |rhs|), closed forms to a relative 1e-8 (ten times the code's relative
SAFETY factor 1e-9).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.linalg import solve_continuous_lyapunov

from certgen.bounds.cascade import SAFETY, ModeGains, mode_gains, switch_bound
from certgen.bounds.filters import design_filters
from certgen.design.lyapunov import LyapunovSolution, solve_lyapunov, verify
from certgen.model.core import CascadeMode, Jump, Model, build_model
from certgen.spec.load import load_spec

SPECS = Path(__file__).resolve().parent.parent / "specs"
PAPER_SPEC = SPECS / "zhang_tanwani_2019_linear.yaml"
REL = 1e-9
NPTS = 4000


def _hurwitz(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return A - (np.linalg.eigvals(A).real.max() + rng.uniform(0.1, 1.0)) * np.eye(n)


def _lyap(rng: np.random.Generator, A: np.ndarray) -> LyapunovSolution:
    """A verified P for A with a random (non-identity) Q, so the bounds are exercised off Q = I."""
    n = A.shape[0]
    R = rng.standard_normal((n, n))
    Q = R @ R.T + 0.1 * np.eye(n)
    P = solve_continuous_lyapunov(A.T, -Q)
    return verify(A, P, "lyapunov", "test")


def _lmin(M: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(M).min())


def _lmax(M: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(M).max())


def _form(u: np.ndarray, M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise u'Mv for the rows of u and v."""
    return np.einsum("ij,jk,ik->i", u, M, v)


def _quad(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise v'Mv for the rows of v."""
    return _form(v, M, v)


def _pair_chis(Ms: list[np.ndarray]) -> list[float]:
    """lambda_max(M_q, M_p) for the ordered pairs (0, 1), (1, 0) of two modes."""
    return [float(sla.eigh(Ms[1 - i], Ms[i], eigvals_only=True).max()) for i in range(2)]


def _assert_le(lhs: np.ndarray, rhs: np.ndarray) -> None:
    """lhs <= rhs pointwise, up to a relative REL of the magnitudes involved."""
    slack = rhs - lhs
    scale = np.abs(lhs) + np.abs(rhs) + 1e-300
    worst = float((slack / scale).min())
    assert worst >= -REL, f"violated: worst relative slack {worst:.3e}"


def _cascade_mode(seed: int, nc: int = 3, no: int = 2, nd: int = 2) -> tuple[CascadeMode, ModeGains]:
    rng = np.random.default_rng(seed)
    A, F = _hurwitz(rng, nc), _hurwitz(rng, no)
    B, G = rng.standard_normal((nc, no)), rng.standard_normal((no, nd))
    mode = CascadeMode(f"m{seed}", A, B, F, G)
    return mode, mode_gains(mode, _lyap(rng, F), _lyap(rng, A))


# --- §2 cascade constants -------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_cascade_constants_closed_forms_and_pointwise(seed: int) -> None:
    """§2: a_o, gamma_o, a_c, gamma_c (with 1/lambda_min(P_o)), nu_bar, a_p, gamma_p; each inequality
    holds at random points of the real vector field."""
    mode, g = _cascade_mode(seed)
    Po, Pc, Qo, Qc = g.P_o, g.P_c, g.lyap_o.Q, g.lyap_c.Q
    a_o = _lmin(Qo) / (2 * _lmax(Po))
    gamma_o = 2 * np.linalg.norm(Po @ mode.G, 2) ** 2 / _lmin(Qo)
    a_c = _lmin(Qc) / (2 * _lmax(Pc))
    gamma_c = 2 * np.linalg.norm(Pc @ mode.B, 2) ** 2 / (_lmin(Qc) * _lmin(Po))
    for code, derived in ((g.a_o, a_o), (g.gamma_o, gamma_o), (g.a_c, a_c), (g.gamma_c, gamma_c)):
        assert code == pytest.approx(derived, rel=10 * SAFETY)
    assert g.nu_bar == pytest.approx(gamma_c / a_o, rel=10 * SAFETY)
    assert g.weight == pytest.approx(4 * g.nu_bar, rel=1e-12)
    assert g.a_p == pytest.approx(min(a_c, 0.75 * a_o), rel=10 * SAFETY)  # w = 4 nu_bar: 0.75 a_o
    rng = np.random.default_rng(100 + seed)
    x = rng.standard_normal((NPTS, 3)) * 10 ** rng.uniform(-2, 2, (NPTS, 1))
    e = rng.standard_normal((NPTS, 2)) * 10 ** rng.uniform(-2, 2, (NPTS, 1))
    d = rng.standard_normal((NPTS, 2)) * 10 ** rng.uniform(-2, 2, (NPTS, 1))
    edot = e @ mode.F.T + d @ mode.G.T
    xdot = x @ mode.A.T + e @ mode.B.T
    vo, vc = _quad(Po, e), _quad(Pc, x)
    vo_dot = 2 * _form(e, Po, edot)
    vc_dot = 2 * _form(x, Pc, xdot)
    d2 = (d**2).sum(axis=1)
    _assert_le(vo_dot, -a_o * vo + gamma_o * d2)
    _assert_le(vc_dot, -a_c * vc + gamma_c * vo)
    for w in (1.01 * g.nu_bar, 2 * g.nu_bar, 4 * g.nu_bar, 20 * g.nu_bar):
        a_p = min(a_c, a_o * (1 - g.nu_bar / w))
        _assert_le(w * vo_dot + vc_dot, -a_p * (w * vo + vc) + w * gamma_o * d2)


def test_paper_gamma_c_without_lambda_min_Po_fails() -> None:
    """§2 / §6: gamma_c = 2||P_c B||^2 / lambda_min(Q_c) (as printed) is not a gain on V_o: rescaling
    P_o by a small t leaves it unchanged while V_o shrinks, and V_c' <= -a_c V_c + gamma_c V_o fails."""
    mode, g = _cascade_mode(7)
    Pc, Qc = g.P_c, g.lyap_c.Q
    gamma_printed = 2 * np.linalg.norm(Pc @ mode.B, 2) ** 2 / _lmin(Qc)
    Po = 1e-4 * g.P_o / _lmin(g.P_o)  # a valid Lyapunov matrix for F (any positive multiple is)
    # margin(x, e) = -a_c V_c + gamma V_o - V_c' as a quadratic form in (x, e): a negative eigenvector is a
    # witness
    N = np.block([[Qc - g.a_c * Pc, -Pc @ mode.B], [-mode.B.T @ Pc, gamma_printed * Po]])
    lam, vec = np.linalg.eigh(N)
    assert lam[0] < 0
    x, e = vec[:3, 0], vec[3:, 0]
    vc_dot = 2 * x @ Pc @ (mode.A @ x + mode.B @ e)
    assert vc_dot > -g.a_c * x @ Pc @ x + gamma_printed * e @ Po @ e
    # the corrected gain for this P_o holds (the quadratic form is PSD)
    gamma_fixed = 2 * np.linalg.norm(Pc @ mode.B, 2) ** 2 / (_lmin(Qc) * _lmin(Po))
    N_fixed = np.block([[Qc - g.a_c * Pc, -Pc @ mode.B], [-mode.B.T @ Pc, gamma_fixed * Po]])
    assert _lmin(N_fixed) >= -REL * np.linalg.norm(N_fixed, 2)


def test_weight_at_or_below_nu_bar_has_no_rate() -> None:
    """§2: with w <= nu_bar the V_o coefficient w a_o - gamma_c is not positive; the code reports no rate."""
    mode, g = _cascade_mode(3)
    low = mode_gains(mode, g.lyap_o, g.lyap_c, weight=0.999 * g.nu_bar)
    assert low.a_p == -math.inf
    assert low.weight * low.a_o - low.gamma_c < 0


# --- §3 jump gain and ADT bound ---------------------------------------------------------------------


def _M(rng: np.random.Generator, nc: int, no: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    Pc = _lyap(rng, _hurwitz(rng, nc)).P
    Po = _lyap(rng, _hurwitz(rng, no)).P
    w = float(rng.uniform(0.1, 10.0))
    return sla.block_diag(Pc, w * Po), Pc, Po, w


@pytest.mark.parametrize("seed", range(4))
def test_exact_chi_is_sup_and_below_defchibar(seed: int) -> None:
    """§3: chi = lambda_max(M_q, M_p) = sup V_q / V_p (attained at the generalised eigenvector, never
    exceeded at random points) and chi <= eq. (defchibar) for identity jumps."""
    rng = np.random.default_rng(seed)
    Mp, Pcp, Pop, wp = _M(rng, 2, 2)
    Mq, Pcq, Poq, wq = _M(rng, 2, 2)
    lam, vec = sla.eigh(Mq, Mp)
    chi = float(lam.max())
    z = rng.standard_normal((20_000, 4))
    ratios = _quad(Mq, z) / _quad(Mp, z)
    assert ratios.max() <= chi * (1 + REL)
    assert ratios.max() >= 0.9 * chi  # random search gets close to the supremum
    v = vec[:, -1]
    assert (v @ Mq @ v) / (v @ Mp @ v) == pytest.approx(chi, rel=1e-9)
    defchibar = max(wq * _lmax(Poq) / (wp * _lmin(Pop)), _lmax(Pcq) / _lmin(Pcp))
    assert chi <= defchibar * (1 + REL)
    chisamp = (wq * _lmax(Poq) + _lmax(Pcq)) / min(wp * _lmin(Pop), _lmin(Pcp))
    assert defchibar <= chisamp * (1 + REL)


def test_printed_mediant_chi_is_below_the_supremum() -> None:
    """§6: the printed chi_bar of Section 5 is a mediant (a + b)/(c + d) of the block ratios a/c, b/d,
    which is below sup V_q/V_p = max(a/c, b/d) unless the two ratios are equal."""
    Mp = np.eye(4)
    Mq = np.diag([10.0, 10.0, 1.0, 1.0])  # (x, e) order: P_c,q = 10 I, w_q P_o,q = I
    chi = float(sla.eigh(Mq, Mp, eigvals_only=True).max())
    mediant = (1.0 + 10.0) / (1.0 + 1.0)
    assert chi == pytest.approx(10.0)
    assert mediant < chi


@pytest.mark.parametrize("seed", range(3))
def test_young_split_of_jump_with_disturbance(seed: int) -> None:
    """§3: V_q(Jz + Ed) <= (1 + eps) z'J'M_qJ z + (1 + 1/eps) lambda_max(E'M_qE) |d|^2."""
    rng = np.random.default_rng(seed)
    Mq = _M(rng, 2, 2)[0]
    J, E = rng.standard_normal((4, 4)), rng.standard_normal((4, 2))
    z = rng.standard_normal((NPTS, 4))
    d = rng.standard_normal((NPTS, 2)) * 10 ** rng.uniform(-3, 3, (NPTS, 1))
    for eps in (1e-3, 0.1, 1.0, 10.0):
        lhs = _quad(Mq, z @ J.T + d @ E.T)
        rhs = (1 + eps) * _quad(J.T @ Mq @ J, z) + (1 + 1 / eps) * _lmax(E.T @ Mq @ E) * (d**2).sum(axis=1)
        _assert_le(lhs, rhs)


def _jump_model() -> tuple[Model, list[ModeGains], float]:
    mode_a, ga = _cascade_mode(11, 2, 1, 1)
    mode_b, gb = _cascade_mode(12, 2, 1, 1)
    rng = np.random.default_rng(13)
    J = np.eye(3) + 0.2 * rng.standard_normal((3, 3))
    J[2, :2] = 0.0  # e+ depends on e (and d) only, as in (eq. jumpSwSys)
    jumps = {("m11", "m12"): Jump(J, np.array([[0.0], [0.0], [0.5]])),
             ("m12", "m11"): Jump(np.eye(3), np.zeros((3, 1)))}
    return Model("cascade", "t", 2, 1, 1, (mode_a, mode_b), (), jumps), [ga, gb], 0.1


def test_switch_bound_is_valid_and_at_least_the_derived_bound() -> None:
    """§3: the code's jump bound V_q(z+) <= chi_bar V_p + rho |d|^2 holds at random points, and its ADT
    bound is no smaller than the derived ln(chi_bar)/a (it is larger by at most ln(1 + eps)/a)."""
    model, gains, eps = _jump_model()
    sb = switch_bound(model, gains, eps)
    by = {g.name: g for g in gains}
    rng = np.random.default_rng(0)
    z, d = rng.standard_normal((NPTS, 3)), rng.standard_normal((NPTS, 1))
    for (p, q), jump in model.jumps.items():
        lhs = _quad(by[q].M(), z @ jump.J.T + d @ jump.E.T)
        rho = sb.rho if np.any(jump.E) else 0.0
        _assert_le(lhs, sb.chi_bar * _quad(by[p].M(), z) + rho * (d**2).sum(axis=1))
    assert sb.a == pytest.approx(min(g.a_p for g in gains))
    assert sb.tau_a_bound is not None
    derived = max(math.log(sb.chi_bar), 0.0) / sb.a
    assert sb.tau_a_bound >= derived * (1 - REL)
    assert sb.tau_a_bound <= (derived + math.log(1 + eps) / sb.a) * (1 + REL)


def test_W_decreases_on_flows_and_at_switches() -> None:
    """§3: W = exp(2 a zeta tau) V_p^2 with zeta in (ln(chi_bar)/a, tau_a): dW/dt <= 2 a W (zeta/tau_a - 1)
    along flows with tau' = 1/tau_a, and W(q, tau - 1) < W(p, tau) at identity switches (d = 0)."""
    rng = np.random.default_rng(5)
    modes_gains = [_cascade_mode(s, 2, 2, 1) for s in (21, 22)]
    Ms = [g.M() for _, g in modes_gains]
    a = min(g.a_p for _, g in modes_gains)
    chi = max(_pair_chis(Ms))
    tau_a = 1.5 * max(math.log(chi), 0.0) / a + 0.1
    zeta = 0.5 * (max(math.log(chi), 0.0) / a + tau_a)
    z = rng.standard_normal((NPTS, 4))
    tau = rng.uniform(1.0, 3.0, NPTS)
    for i, (mode, _g) in enumerate(modes_gains):
        Acl = np.block([[mode.A, mode.B], [np.zeros((2, 2)), mode.F]])
        V = _quad(Ms[i], z)
        Vdot = 2 * _form(z, Ms[i], z @ Acl.T)
        W = np.exp(2 * a * zeta * tau) * V**2
        Wdot = np.exp(2 * a * zeta * tau) * (2 * a * zeta / tau_a * V**2 + 2 * V * Vdot)
        _assert_le(Wdot, 2 * a * W * (zeta / tau_a - 1))
        Wq = np.exp(2 * a * zeta * (tau - 1)) * _quad(Ms[1 - i], z) ** 2
        assert np.all(Wq < W)


# --- §4 sampled-data model ----------------------------------------------------------------------------


def test_sampled_error_dynamics_from_plant_and_observer() -> None:
    """§4: with e = z - x, d_y = y_d - y, d_z = z_d - z and u = -K z_d, the plant and observer give
    e' = (A - LC) e + L d_y and x' = (A - BK) x - BK e - BK d_z; certgen.model.core builds exactly these."""
    model = build_model(load_spec(PAPER_SPEC).spec)
    rng = np.random.default_rng(0)
    for sm, casc in zip(model.sampled, model.modes, strict=True):
        A, B, C, L, K = sm.A, sm.B, sm.C, sm.L, sm.K
        for _ in range(50):
            x, z, zd = rng.standard_normal(2), rng.standard_normal(2), rng.standard_normal(2)
            yd = rng.standard_normal(1)
            ud = -K @ zd
            xdot = A @ x + B @ ud
            zdot = A @ z + B @ ud + L @ (yd - C @ z)
            e, dy, dz = z - x, yd - C @ x, zd - z
            np.testing.assert_allclose(zdot - xdot, (A - L @ C) @ e + L @ dy, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(xdot, (A - B @ K) @ x - B @ K @ e - B @ K @ dz, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(casc.A @ x + casc.B @ e + sm.B_z @ dz, xdot, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(casc.F @ e + casc.G @ dy, zdot - xdot, rtol=1e-12, atol=1e-12)


def _paper_gains() -> tuple[Model, list[ModeGains]]:
    model = build_model(load_spec(PAPER_SPEC).spec)
    gains = []
    for sm in model.sampled:
        lo, lc = solve_lyapunov(sm.cascade.F, "lyapunov"), solve_lyapunov(sm.cascade.A, "lyapunov")
        gains.append(mode_gains(sm.cascade, lo, lc, B_z=sm.B_z))
    return model, gains


def test_sampled_L5_constants_pointwise() -> None:
    """§4: the three-term Young split gives V_c' <= -a_c V_c + gamma_c V_o + gamma_c_d |d_z|^2 with
    gamma_c = 4||P_c BK||^2/(lambda_min(Q_c) lambda_min(P_o)), gamma_c_d = 4||P_c BK||^2/lambda_min(Q_c)."""
    model, gains = _paper_gains()
    rng = np.random.default_rng(1)
    for sm, g in zip(model.sampled, gains, strict=True):
        BK = sm.B @ sm.K
        b2 = np.linalg.norm(g.P_c @ BK, 2) ** 2
        qc = _lmin(g.lyap_c.Q)
        assert g.gamma_c == pytest.approx(4 * b2 / (qc * _lmin(g.P_o)), rel=10 * SAFETY)
        assert g.gamma_c_d == pytest.approx(4 * b2 / qc, rel=10 * SAFETY)
        x, e, dz = (rng.standard_normal((NPTS, 2)) * 10 ** rng.uniform(-2, 2, (NPTS, 1)) for _ in range(3))
        xdot = x @ (sm.A - BK).T - e @ BK.T - dz @ BK.T
        vc_dot = 2 * _form(x, g.P_c, xdot)
        rhs = -g.a_c * _quad(g.P_c, x) + g.gamma_c * _quad(g.P_o, e) + g.gamma_c_d * (dz**2).sum(axis=1)
        _assert_le(vc_dot, rhs)


# --- §5 sampling design and Theorem 2 --------------------------------------------------------------------


@pytest.mark.parametrize("lam", [0.1, 0.5, 0.9])
def test_flow_set_decrease_of_S(lam: float) -> None:
    """§5: on the flow set, S = V_p + eta_o + eta_c satisfies S' <= -r_p S with the k's of the module
    docstring; D2-D3 as designed give k_eo, k_ec >= lambda beta, k_c >= lambda a_c and
    k_o >= (2 + lambda) gamma_c."""
    model, gains = _paper_gains()
    rng = np.random.default_rng(2)
    for sm, g in zip(model.sampled, gains, strict=True):
        f = design_filters(sm, g, lam)
        po, pc, c2, w = _lmin(g.P_o), _lmin(g.P_c), np.linalg.norm(sm.C, 2) ** 2, g.weight
        k_o = w * g.a_o - g.gamma_c - f.rho_c / (2 * po)
        k_c = g.a_c - f.rho_o * c2 / pc - f.rho_c / (2 * pc)
        k_eo = f.beta_o - (w * g.gamma_o + f.gammaf_o) * f.mu_o**2
        k_ec = f.beta_c - (g.gamma_c_d + f.gammaf_c) * f.mu_c**2
        for code, derived in ((f.k_o, k_o), (f.k_c, k_c), (f.k_eo, k_eo), (f.k_ec, k_ec)):
            assert code == pytest.approx(derived, rel=1e-12)
        r = min(k_o / w, k_c, k_eo, k_ec)
        assert k_eo >= lam * f.beta_o * (1 - 1e-8) and k_ec >= lam * f.beta_c * (1 - 1e-8)
        assert k_c >= lam * g.a_c * (1 - 1e-8) and k_o >= (2 + lam) * g.gamma_c * (1 - 1e-8)
        # pointwise on the real closed loop, d's on or inside the event thresholds
        x, e = rng.standard_normal((NPTS, 2)), rng.standard_normal((NPTS, 2))
        eta_o, eta_c = 10 ** rng.uniform(-4, 2, NPTS), 10 ** rng.uniform(-4, 2, NPTS)
        u = rng.standard_normal((NPTS, 2))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        radius = np.where(rng.uniform(size=NPTS) < 0.5, 1.0, rng.uniform(size=NPTS))  # half on the boundary
        dz = u * (f.mu_c * np.sqrt(eta_c) * radius)[:, None]
        dy = (f.mu_o * np.sqrt(eta_o) * rng.uniform(-1, 1, NPTS))[:, None]
        BK = sm.B @ sm.K
        xdot = x @ (sm.A - BK).T - e @ BK.T - dz @ BK.T
        edot = e @ (sm.A - sm.L @ sm.C).T + dy @ sm.L.T
        y, zz = x @ sm.C.T, x + e
        S = w * _quad(g.P_o, e) + _quad(g.P_c, x) + eta_o + eta_c
        vp_dot = 2 * w * _form(e, g.P_o, edot) + 2 * _form(x, g.P_c, xdot)
        Sdot = (vp_dot
                - f.beta_o * eta_o + f.rho_o * (y**2).sum(axis=1) + f.gammaf_o * (dy**2).sum(axis=1)
                - f.beta_c * eta_c + f.rho_c * (zz**2).sum(axis=1) / 4 + f.gammaf_c * (dz**2).sum(axis=1))
        _assert_le(Sdot, -r * S)


def test_printed_section5_choices_break_the_decrease() -> None:
    """§6: mu_o with (1 + nu_bar) instead of (w + 1) makes k_eo negative; the printed rho_o (proportional
    to lambda_min(P_o)) makes k_c negative once P_o is rescaled (V_o -> t V_o, w -> w/t leaves V_p fixed)."""
    model, gains = _paper_gains()
    lam, eps = 0.5, 0.1
    for sm, g in zip(model.sampled, gains, strict=True):
        mu2 = (1 - lam) * g.a_o / ((1 + g.nu_bar) * g.gamma_o)
        assert g.a_o - (g.weight + 1) * g.gamma_o * mu2 < 0
        f = design_filters(sm, g, lam)
        c2, pc = np.linalg.norm(sm.C, 2) ** 2, _lmin(g.P_c)
        t = 10 * g.a_c * pc / ((1 - 2 * eps) * _lmin(g.P_o))
        rho_o_printed = (1 - 2 * eps) * t * _lmin(g.P_o) / c2
        assert g.a_c - rho_o_printed * c2 / pc - f.rho_c / (2 * pc) < 0


def test_switch_S_gain_and_theorem2_bound() -> None:
    """§5: at a switch S+ = V_q + eta <= max(chi, 1) S with chi = max_{p != q} lambda_max(M_q, M_p) <=
    (chiSamp); chi >= 1 for two modes; tau_a > ln(max(chi, 1)) / min_p r_p (the lambda cancels)."""
    model, gains = _paper_gains()
    Ms = [g.M() for g in gains]
    chis = _pair_chis(Ms)
    assert chis[0] * chis[1] >= 1 - 1e-12
    chi = max(chis)
    for i in range(2):
        gp, gq = gains[i], gains[1 - i]
        samp = (gq.weight * _lmax(gq.P_o) + _lmax(gq.P_c)) / min(gp.weight * _lmin(gp.P_o), _lmin(gp.P_c))
        assert chis[i] <= samp * (1 + REL)
    rng = np.random.default_rng(3)
    z, eta = rng.standard_normal((NPTS, 4)), 10 ** rng.uniform(-3, 3, (NPTS, 1)) * rng.uniform(size=(NPTS, 2))
    for i in range(2):
        S = _quad(Ms[i], z) + eta.sum(axis=1)
        _assert_le(_quad(Ms[1 - i], z) + eta.sum(axis=1), max(chi, 1.0) * S)
    lam = 0.5
    rates = [design_filters(sm, g, lam).rate for sm, g in zip(model.sampled, gains, strict=True)]
    c0 = min(rates) / lam
    zeta_star = math.log(max(chi, 1.0)) / c0
    assert zeta_star / lam == pytest.approx(math.log(chi) / min(rates), rel=1e-12)


# --- §6 the paper's mode 2 ------------------------------------------------------------------------------


def _sat(s: float) -> float:
    return min(1.0, max(-1.0, s))


def _mode2(x: np.ndarray, sign: float) -> np.ndarray:
    """Paper's mode 2 with z = x (exact observer): u = sign * sat(z1) - 2 z1 - 2 z2."""
    u = sign * _sat(x[0]) - 2 * x[0] - 2 * x[1]
    return np.array([x[1] + 0.25 * abs(x[0]), _sat(x[0]) + u])


def _jacobian(x: np.ndarray, sign: float, h: float = 1e-6) -> np.ndarray:
    return np.column_stack([(_mode2(x + h * c, sign) - _mode2(x - h * c, sign)) / (2 * h) for c in np.eye(2)])


def test_printed_mode2_has_a_second_equilibrium_and_is_unstable() -> None:
    """§6: with u = +sat(z1) + K2 z, (4/3, -1/3) is an equilibrium (exactly, in sympy) and the Jacobian at
    (0.5, 0) has the eigenvalue +0.25."""
    import sympy as sp

    x1, x2 = sp.Rational(4, 3), sp.Rational(-1, 3)
    sat = sp.Min(1, sp.Max(-1, x1))
    assert sp.simplify(x2 + sp.Rational(1, 4) * sp.Abs(x1)) == 0
    assert sp.simplify(sat + (sat - 2 * x1 - 2 * x2)) == 0
    np.testing.assert_allclose(_mode2(np.array([4 / 3, -1 / 3]), +1.0), 0.0, atol=1e-15)
    eig = np.linalg.eigvals(_jacobian(np.array([0.5, 0.0]), +1.0))
    assert eig.real.max() == pytest.approx(0.25, abs=1e-6)


def test_corrected_mode2_is_hurwitz_on_both_sides() -> None:
    """§6: with u = -sat(z1) + K2 z the Jacobians at x1 = +-0.5 (and +-2) are Hurwitz; the half-plane return
    map on x1 = 0 contracts by exp(pi sigma_+/omega_+ + pi sigma_-/omega_-) < 1."""
    factors = []
    for x1 in (0.5, -0.5, 2.0, -2.0):
        eig = np.linalg.eigvals(_jacobian(np.array([x1, 0.0]), -1.0))
        assert eig.real.max() < 0
        factors.append(math.pi * eig.real[0] / abs(eig.imag[0]))
    assert math.exp(factors[0] + factors[1]) < 1
