"""Property tests for dwell.py (tolerances stated per test)."""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from certgen.bounds import dwell

PAIRS: dict[str, list[np.ndarray]] = {
    "P1": [np.array([[0, 1], [-10, -1.0]]), np.array([[0, 1], [-0.1, -0.5]])],
    "P2": [np.array([[0, 1], [-2, -1.0]]), np.array([[0, 1], [-9, -1.0]])],
    "P3": [np.array([[-1, -1, 1], [-1, -1, 0], [-2, 1, -1.0]]), np.array([[-1, 0, 6], [-2, -1, -5], [0, 3, -1.0]])],
}
#: Published Geromel-Colaneri values (Briat 2015, Table 1), 4 digits.
GC_PUBLISHED = {"P1": 2.7508, "P2": 0.6222, "P3": 1.9134}
#: Lifting degree used for the refined certificate per pair.
DEGREE = {"P1": 4, "P2": 6, "P3": 2}


def stacked(As: list[np.ndarray]) -> list[np.ndarray]:
    """The cascade form (x, e) with B = 0, F = -1."""
    n = As[0].shape[0]
    out = []
    for A in As:
        S = np.zeros((n + 1, n + 1))
        S[:n, :n] = A
        S[n, n] = -1.0
        out.append(S)
    return out


@cache
def gc(name: str) -> dwell.MdtCertificate:
    return dwell.mdt_certificate(PAIRS[name])


@cache
def refined(name: str) -> dwell.MdtCertificate:
    d = DEGREE[name]
    return dwell.mdt_refined(PAIRS[name], degree=d)


@cache
def mdt_lb(name: str) -> dwell.Witness:
    w = dwell.mdt_lower_bound(PAIRS[name])
    assert w is not None
    return w


@cache
def adt_lb(name: str, n0: int) -> dwell.Witness:
    w = dwell.adt_lower_bound(PAIRS[name], None, n0)
    assert w is not None
    return w


def rho_by_ode(As: list[np.ndarray], modes: tuple[int, ...], dwells: tuple[float, ...]) -> float:
    """Monodromy by numerical integration (independent of any matrix exponential), rtol 1e-11."""
    n = As[0].shape[0]
    Phi = np.eye(n)
    for i, d in zip(modes, dwells, strict=True):
        if d > 0:
            sol = solve_ivp(lambda t, y, A=As[i]: (A @ y.reshape(n, n)).ravel(), (0.0, d), Phi.ravel(),
                            method="DOP853", rtol=1e-12, atol=1e-14)
            Phi = sol.y[:, -1].reshape(n, n)
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


# ---- certificates ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_gc_matches_published_value(name: str) -> None:
    # Bisection tolerance 1e-4 relative, plus the 4-digit rounding of the published value.
    c = gc(name)
    assert c.status == "verified"
    assert abs(c.T - GC_PUBLISHED[name]) <= 2e-4 * GC_PUBLISHED[name] + 1e-4
    assert c.width <= 1e-4 * c.T + 1e-12 and c.infeasible_T < c.T


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_gc_certificate_reverified_independently(name: str) -> None:
    # Re-check the returned P's at the returned T with scipy expm: strict inequalities (margin > 0).
    c = gc(name)
    As, T = PAIRS[name], c.T
    P = [p[0] for p in c.P]
    for i, j in itertools.permutations(range(2), 2):
        E = sla.expm(As[i] * T)
        assert np.linalg.eigvalsh(E.T @ P[j] @ E - P[i])[-1] < 0
        assert np.linalg.eigvalsh(As[i].T @ P[i] + P[i] @ As[i])[-1] < 0
        assert np.linalg.eigvalsh(P[i])[0] > 0


def test_gc_stacked_cascade_gives_same_mdt() -> None:
    # The decoupled stable e-stage does not change the G&C value (to the bisection tolerance, 2e-4 rel.).
    c = dwell.mdt_certificate(stacked(PAIRS["P2"]))
    assert c.status == "verified"
    assert abs(c.T - gc("P2").T) <= 2e-4 * gc("P2").T


def test_gc_restart_below_infeasible_end_certifies_nothing_smaller() -> None:
    # Monotonicity of G&C in T: a second bisection started just below the reported infeasible end (from the
    # other side, coarse tolerance) must not certify any T below that end.
    c = gc("P1")
    c2 = dwell.mdt_certificate(PAIRS["P1"], t_start=0.99 * c.infeasible_T, tol=1e-2)
    assert c2.T >= c.infeasible_T


@pytest.mark.parametrize("name", ["P1", "P2"])
def test_refined_is_tighter_than_gc(name: str) -> None:
    r = refined(name)
    assert r.status == "verified" and r.margin > 0
    assert r.T <= gc(name).T


def test_lift_exponential_identity() -> None:
    # expm(A_d t) = U' expm(A t)^{⊗d} U (to 1e-12), the fact the lifted certificate rests on.
    A = PAIRS["P3"][1]
    for d in (2, 3):
        LA, _ = dwell.lift([A, A], None, d)
        U = dwell.sym_basis(3, d)
        E = sla.expm(0.7 * A)
        K = E
        for _ in range(d - 1):
            K = np.kron(K, E)
        assert np.allclose(sla.expm(0.7 * LA[0]), U.T @ K @ U, atol=1e-12)


def test_clock_certificate_is_sound_and_not_below_gc() -> None:
    # Piecewise-linear clock-dependent P_i(s) is a restriction of the exact clock condition, which is
    # equivalent to G&C (DERIVATION §D2): so its T is verified and >= G&C's infeasible end.
    c = dwell.mdt_certificate_clock(PAIRS["P2"], segments=6)
    assert c.status == "verified" and c.margin > 0
    assert c.T >= gc("P2").infeasible_T


# ---- signals ---------------------------------------------------------------------------------------------


def brute_adt(dwells: list[float], n0: float, periods: int = 6) -> float:
    """Largest admissible tau_a by enumerating all windows over several periods."""
    d = np.tile(np.array(dwells, dtype=float), periods)
    t = np.concatenate([[0.0], np.cumsum(d)])  # switch times t_0 .. (t_0 = first switch at 0)
    best = math.inf
    for a in range(len(t)):
        for b in range(a, len(t)):
            n = b - a + 1
            if n > n0:
                best = min(best, (t[b] - t[a]) / (n - n0))
    return best


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("n0", [1, 1.5, 2, 3, 4])
def test_signal_adt_matches_brute_force(seed: int, n0: float) -> None:
    # Exact formula vs enumeration of windows over 6 periods (upper bound on the inf): equal to 1e-12 rel.
    # once the limit sum(d)/m is included (the enumeration approaches it from above).
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 7))
    d = list(rng.exponential(1.0, size=m))
    exact = dwell.signal_adt(d, n0)
    brute = min(brute_adt(d, n0, periods=8), sum(d) / m)
    assert exact == pytest.approx(brute, rel=1e-12)


def test_signal_adt_n0_one_is_min_dwell() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        d = list(rng.exponential(1.0, size=int(rng.integers(2, 8))))
        assert dwell.signal_adt(d, 1) == pytest.approx(min(d), rel=1e-14)


def test_check_signal_against_ode() -> None:
    # Two independent monodromy computations agree to 1e-8 relative.
    r1 = dwell.check_signal(PAIRS["P3"], None, (0, 1, 0, 1), (0.3, 1.2, 0.7, 2.0))
    r2 = rho_by_ode(PAIRS["P3"], (0, 1, 0, 1), (0.3, 1.2, 0.7, 2.0))
    assert r1 == pytest.approx(r2, rel=1e-8)


# ---- lower bounds and brackets ---------------------------------------------------------------------------


def _recheck(name: str, w: dwell.Witness) -> None:
    As = PAIRS[name]
    assert w.rho > 1 + dwell.RHO_MARGIN
    assert dwell.check_signal(As, None, w.modes, w.dwells) > 1 + dwell.RHO_MARGIN
    # ODE-based monodromy (no expm at all): unstable with the same margin up to integration error 1e-10.
    assert rho_by_ode(As, w.modes, w.dwells) > 1 + dwell.RHO_MARGIN - 1e-10
    assert dwell.signal_adt(w.dwells, w.n0) == pytest.approx(w.bound, rel=1e-12)


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_mdt_witness_rechecked_and_bracket(name: str) -> None:
    w = mdt_lb(name)
    _recheck(name, w)
    # Both directions: certified MDT never below a destabilising signal's MDT, and the bracket is tight.
    for c in (gc(name), refined(name)):
        assert c.T > w.bound
    assert refined(name).T / w.bound <= 1.02 + 1e-3  # target 1.02; measured ratios in docs/dwell_time.md


#: certgen's N0-uniform Corollary 1 ADT bounds for these pairs (computed by certgen, not by dwell.py): an
#: independent certified upper bound that every destabilising signal must stay below.
CERTGEN_ADT = {"P1": 5.482, "P2": 0.811, "P3": 11.70}


@pytest.mark.parametrize("name", ["P2"])  # one pair: the ADT search takes 3-6 s per pair
def test_adt_n0_2_witness_rechecked(name: str) -> None:
    w = adt_lb(name, 2)
    _recheck(name, w)
    # Every MDT witness is also an ADT(N0 = 2) witness with its exact tau_a*, so the ADT search must do at least
    # as well (search tolerance 1e-3 rel.).
    assert w.bound >= dwell.signal_adt(mdt_lb(name).dwells, 2) * (1 - 1e-3)
    assert w.bound < CERTGEN_ADT[name]  # the certgen bound must stay above any destabilising signal
    assert CERTGEN_ADT[name] / w.bound <= 1.1  # and the bracket is within 10 %


def test_adt_with_n0_one_is_mdt() -> None:
    w1 = dwell.adt_lower_bound(PAIRS["P2"], None, 1, lengths=(2,))
    assert w1 is not None
    assert w1.bound == pytest.approx(mdt_lb("P2").bound, rel=1e-3)


def test_adt_lower_bounds_monotone_in_n0() -> None:
    # A larger N0 admits more signals, so the best bound can only grow (tolerance 1e-3 rel. for search).
    w3 = dwell.adt_lower_bound(PAIRS["P2"], None, 3, lengths=(2,))
    assert w3 is not None
    b = [adt_lb("P2", 2).bound, w3.bound]
    assert b[1] >= b[0] * (1 - 1e-3)
