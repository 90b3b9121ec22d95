"""Check stage: the grid checks must catch wrong constants, and their witnesses must really violate.

Each wrong constant is planted with ``dataclasses.replace`` and is wrong by a derivation, not by
luck: doubling a_o removes the room the Young split of 2 e'P_o G d needs (at d = 0 the margin is
e'Q_o e - 2 a_o e'P_o e, which is 0 along the extremal direction, so any small d of the right sign
breaks it); doubling a_p does the same for V_p; halving gamma_c or chi_bar goes below the supremum
of the corresponding ratio. Every witness is re-evaluated here with numpy, from the raw matrices.
"""

from __future__ import annotations

import dataclasses
from itertools import permutations

import numpy as np
import pytest

from certgen.bounds.cascade import ModeGains, mode_gains, switch_bound
from certgen.check.cascade import cascade_checks, sample_points
from certgen.check.grid import RADII
from certgen.design.lyapunov import solve_lyapunov
from certgen.model.core import CascadeMode, Jump, Model
from certgen.numeric import TOL

POINTS = 2000
VO = "V_o' <= -a_o V_o + gamma_o |d|^2"
VC = "V_c' <= -a_c V_c + gamma_c V_o"
VP = "V_p' <= -a_p V_p + gamma_p |d|^2"
VP_LMI = "V_p' <= -a_p V_p + gamma_p |d|^2 (as a matrix inequality)"
JUMP = "V_q(x+, e+) <= chi_bar V_p(x, e) + rho |d|^2"


def random_model(seed: int, with_d: bool = False, nc: int = 2, no: int = 2, nd: int = 1) -> Model:
    rng = np.random.default_rng(seed)
    modes = []
    for name in ("p", "q"):
        A = rng.standard_normal((nc, nc))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.3, 2.0)) * np.eye(nc)
        F = rng.standard_normal((no, no))
        F -= (np.max(np.linalg.eigvals(F).real) + rng.uniform(0.3, 2.0)) * np.eye(no)
        modes.append(CascadeMode(name, A, rng.standard_normal((nc, no)), F, rng.standard_normal((no, nd))))
    J = np.eye(nc + no)
    E = np.zeros((nc + no, nd))
    if with_d:
        J[:nc, :] += 0.2 * rng.standard_normal((nc, nc + no))
        J[nc:, nc:] *= 0.7
        E[nc:, :] = rng.standard_normal((no, nd))
    jumps = {(a.name, b.name): Jump(J, E) for a, b in permutations(modes, 2)}
    return Model("cascade", "t", nc, no, nd, tuple(modes), (), jumps)


def design(model: Model, objective: str = "max-decay") -> list[ModeGains]:
    return [mode_gains(m, solve_lyapunov(m.F, objective), solve_lyapunov(m.A, objective))
            for m in model.modes]


def find(checks: list, name: str, mode: str) -> object:
    hits = [c for c in checks if c.name == name and c.mode == mode]
    assert len(hits) == 1, [(c.name, c.mode) for c in checks]
    return hits[0]


def unpack(witness: dict[str, float], nc: int, no: int, nd: int, prefixes: str) -> dict[str, np.ndarray]:
    """The witness dict as vectors x, e, d (only the blocks named in ``prefixes``)."""
    sizes = {"x": nc, "e": no, "d": nd}
    assert set(witness) == {f"{p}{i + 1}" for p in prefixes for i in range(sizes[p])}
    return {p: np.array([witness[f"{p}{i + 1}"] for i in range(sizes[p])]) for p in prefixes}


# --- violations, recomputed by hand: each returns rhs - lhs of the inequality at the witness ----------

def vo_margin(mode: CascadeMode, g: ModeGains, e: np.ndarray, d: np.ndarray) -> float:
    edot = mode.F @ e + mode.G @ d
    return float(-g.a_o * e @ g.P_o @ e + g.gamma_o * d @ d - 2 * e @ g.P_o @ edot)


def vc_margin(mode: CascadeMode, g: ModeGains, x: np.ndarray, e: np.ndarray) -> float:
    xdot = mode.A @ x + mode.B @ e
    return float(-g.a_c * x @ g.P_c @ x + g.gamma_c * e @ g.P_o @ e - 2 * x @ g.P_c @ xdot)


def vp_margin(mode: CascadeMode, g: ModeGains, x: np.ndarray, e: np.ndarray, d: np.ndarray) -> float:
    xdot = mode.A @ x + mode.B @ e
    edot = mode.F @ e + mode.G @ d
    vp = g.weight * e @ g.P_o @ e + x @ g.P_c @ x
    vdot = 2 * g.weight * e @ g.P_o @ edot + 2 * x @ g.P_c @ xdot
    return float(-g.a_p * vp + g.gamma_p * d @ d - vdot)


def V(g: ModeGains, x: np.ndarray, e: np.ndarray) -> float:
    return float(x @ g.P_c @ x + g.weight * e @ g.P_o @ e)


@pytest.mark.parametrize("with_d", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_correct_constants_pass_every_check(seed: int, with_d: bool) -> None:
    model = random_model(seed, with_d)
    gains = design(model)
    sb = switch_bound(model, gains, 0.3 if with_d else None)
    checks = cascade_checks(model, gains, sb, POINTS)
    bad = [(c.name, c.mode, c.worst_margin) for c in checks if c.status != "passed"]
    assert not bad
    names = {(c.name, c.mode) for c in checks}
    for m in ("p", "q"):
        assert {(VO, m), (VC, m), (VP, m), (VP_LMI, m)} <= names
    assert {(JUMP, "p->q"), (JUMP, "q->p")} <= names
    for c in checks:
        if c.method == "grid":
            assert c.points >= POINTS and c.worst_margin >= -TOL and c.witness is None


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("which", ["p", "q"])
def test_doubled_a_p_fails_with_a_real_witness(seed: int, which: str) -> None:
    model = random_model(seed)
    gains = design(model)
    sb = switch_bound(model, gains, None)
    i = [g.name for g in gains].index(which)
    bad = list(gains)
    bad[i] = dataclasses.replace(gains[i], a_p=2 * gains[i].a_p)
    checks = cascade_checks(model, bad, sb, POINTS)
    c = find(checks, VP, which)
    assert c.status == "failed" and c.worst_margin < -TOL and c.witness is not None
    w = unpack(c.witness, 2, 2, 1, "xed")
    m = vp_margin(model.modes[i], bad[i], w["x"], w["e"], w["d"])
    assert m < 0  # V_p' + a_p V_p - gamma_p |d|^2 > 0 at the witness
    norm2 = sum(float(v @ v) for v in w.values())
    assert c.worst_margin == pytest.approx(m / norm2, rel=1e-6)
    assert find(checks, VP_LMI, which).status == "failed"
    # the other mode, with its true constants, is unaffected
    other = "q" if which == "p" else "p"
    assert find(checks, VP, other).status == "passed"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_doubled_a_o_fails_with_a_real_witness(seed: int) -> None:
    model = random_model(seed)
    gains = design(model)
    sb = switch_bound(model, gains, None)
    bad = [dataclasses.replace(gains[0], a_o=2 * gains[0].a_o), gains[1]]
    checks = cascade_checks(model, bad, sb, POINTS)
    c = find(checks, VO, "p")
    assert c.status == "failed" and c.worst_margin < -TOL and c.witness is not None
    w = unpack(c.witness, 2, 2, 1, "ed")
    m = vo_margin(model.modes[0], bad[0], w["e"], w["d"])
    assert m < 0
    assert c.worst_margin == pytest.approx(m / float(w["e"] @ w["e"] + w["d"] @ w["d"]), rel=1e-6)
    assert find(checks, VO, "q").status == "passed"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_halved_gamma_c_fails_with_a_real_witness(seed: int) -> None:
    model = random_model(seed)
    gains = design(model)
    sb = switch_bound(model, gains, None)
    bad = [gains[0], dataclasses.replace(gains[1], gamma_c=0.25 * gains[1].gamma_c)]
    checks = cascade_checks(model, bad, sb, POINTS)
    c = find(checks, VC, "q")
    assert c.status == "failed" and c.worst_margin < -TOL and c.witness is not None
    w = unpack(c.witness, 2, 2, 1, "xe")
    assert vc_margin(model.modes[1], bad[1], w["x"], w["e"]) < 0


@pytest.mark.parametrize("with_d", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_halved_chi_bar_fails_with_a_real_witness(seed: int, with_d: bool) -> None:
    model = random_model(seed, with_d)
    gains = design(model)
    sb = switch_bound(model, gains, 0.3 if with_d else None)
    bad_sb = dataclasses.replace(sb, chi_bar=0.5 * sb.chi_bar)
    checks = cascade_checks(model, gains, bad_sb, POINTS)
    by = {g.name: g for g in gains}
    failed = [c for c in checks if c.name == JUMP and c.status == "failed"]
    assert failed  # at least the pair that set chi_bar
    assert sb.chi_pair is not None
    assert "->".join(sb.chi_pair) in {c.mode for c in failed}
    for c in failed:
        assert c.worst_margin < -TOL and c.witness is not None
        p, q = c.mode.split("->")
        w = unpack(c.witness, 2, 2, 1, "xed")
        jump = model.jumps[(p, q)]
        z = np.concatenate([w["x"], w["e"]])
        zp = jump.J @ z + jump.E @ w["d"]
        rho = bad_sb.rho if with_d else 0.0
        lhs = V(by[q], zp[:2], zp[2:])
        assert lhs > bad_sb.chi_bar * V(by[p], w["x"], w["e"]) + rho * float(w["d"] @ w["d"])
    lmi_name = ("[chi_bar M_p, 0; 0, rho I] - [J E]'M_q[J E] >= 0" if with_d
                else "chi_bar M_p - J'M_q J >= 0")
    assert find(checks, lmi_name, "->".join(sb.chi_pair)).status == "failed"


def test_halved_rho_fails_when_jumps_carry_d() -> None:
    model = random_model(3, with_d=True)
    gains = design(model)
    sb = switch_bound(model, gains, 0.3)
    # rho multiplies |d|^2 only: near z = 0 the jump bound is V_q(E d) <= rho |d|^2, and rho is tight
    # up to the (1 + 1/eps) factor, so a rho below lambda_max(E'M_q E) must fail
    by = {g.name: g for g in gains}
    top = [float(np.linalg.eigvalsh(j.E.T @ by[q].M() @ j.E).max()) for (_, q), j in model.jumps.items()]
    bad_sb = dataclasses.replace(sb, rho=0.5 * min(top))
    checks = cascade_checks(model, gains, bad_sb, POINTS)
    failed = [c for c in checks if c.name == JUMP and c.status == "failed"]
    assert failed
    for c in failed:
        p, q = c.mode.split("->")
        w = unpack(c.witness, 2, 2, 1, "xed")
        jump = model.jumps[(p, q)]
        zp = jump.J @ np.concatenate([w["x"], w["e"]]) + jump.E @ w["d"]
        rhs = bad_sb.chi_bar * V(by[p], w["x"], w["e"]) + bad_sb.rho * float(w["d"] @ w["d"])
        assert V(by[q], zp[:2], zp[2:]) > rhs


@pytest.mark.parametrize("dim", [1, 2, 3, 5])
@pytest.mark.parametrize("count", [200, 2000])
def test_sample_points_cover_several_radii(dim: int, count: int) -> None:
    pts = sample_points(dim, count, seed=4)
    assert pts.shape == (count, dim)
    assert np.all(np.isfinite(pts))
    norms = np.linalg.norm(pts, axis=1)
    assert norms.min() == pytest.approx(min(RADII), rel=1e-12)
    assert norms.max() >= max(RADII) * (1 - 1e-12)
    assert norms.max() <= max(RADII) * (1 + 1e-12)  # the box (|w_i| <= 10) stays inside the largest sphere
    for r in RADII:  # every sphere is populated
        assert np.sum(np.isclose(norms, r, rtol=1e-12)) >= (count - 2 * dim) // (2 * len(RADII))
    # the coordinate axes, both signs
    for i in range(dim):
        for s in (1.0, -1.0):
            assert np.any(np.all(pts == s * np.eye(dim)[i], axis=1))
    # points of the sphere of radius 1 are spread in direction, not clustered
    unit = pts[np.isclose(norms, 1.0, rtol=1e-12)]
    if dim > 1:
        assert np.abs(unit.mean(axis=0)).max() < 0.3


def test_sample_points_are_deterministic() -> None:
    np.testing.assert_array_equal(sample_points(3, 500, seed=1), sample_points(3, 500, seed=1))
    assert not np.array_equal(sample_points(3, 500, seed=1), sample_points(3, 500, seed=2))
