"""One quadratic Lyapunov function for every mode (issue #19, docs/dwell_time.md §D8): the bracket closed at 0.

Each test asserts a property that could fail: the returned P decreases along every mode (eigenvalues recomputed
here), a pair that switching destabilises gets no common P (a destabilising signal is exhibited independently by
a matrix-exponential product), the nonlinear cascade's P decreases along the true vector field at sampled states,
the sampled loop's common S does not increase along a simulated run with fast switching, and verify rejects a
tampered certificate. Tolerances: eigenvalues in floating point (strict signs); S along the simulation to a
relative 1e-6 (the simulator's event location and integration tolerances, as in test_simulate.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from certgen.bounds import dwell
from certgen.check.verify import run_verify
from certgen.pipeline import Options, run_analysis
from certgen.simulate.engine import SimOptions, simulate
from certgen.spec.load import load_spec
from tests.helpers import SPECS

#: Briat's pair 1 (docs/dwell_time.md): two Hurwitz modes that fast switching destabilises
PAIR1 = [np.array([[0.0, 1.0], [-10.0, -1.0]]), np.array([[0.0, 1.0], [-0.1, -0.5]])]


def test_a_common_P_decreases_along_every_mode_and_jump() -> None:
    A1 = np.array([[-1.0, 0.5], [0.0, -2.0]])
    A2 = np.array([[-1.5, 0.0], [0.3, -1.0]])
    J = 0.5 * np.eye(2)
    c = dwell.common_certificate([[A1], [A2]], {(0, 1): J, (1, 0): np.eye(2)})
    assert c is not None
    for A in (A1, A2):
        assert np.linalg.eigvalsh(A.T @ c.P + c.P @ A).max() < 0
    assert np.linalg.eigvalsh(c.P).min() > 0
    # J = I/2 shrinks V by 4 exactly; the identity jump is not counted
    assert c.mu == pytest.approx(0.25, rel=1e-9)
    assert c.a > 0


def test_no_common_P_where_switching_destabilises() -> None:
    assert dwell.common_certificate([[A] for A in PAIR1]) is None
    # none can exist: this periodic signal (the N0 = 2 witness) grows, by an independent product
    M = sla.expm(PAIR1[1] * 9.95) @ sla.expm(PAIR1[0] * 0.46)
    assert max(abs(np.linalg.eigvals(M))) > 1


def test_a_growing_jump_has_no_common_P() -> None:
    A = -np.eye(2)
    assert dwell.common_certificate([[A], [A]], {(0, 1): 2.0 * np.eye(2), (1, 0): np.eye(2)}) is None


def _analysed(name: str, tmp: pytest.TempPathFactory) -> tuple[object, Path]:
    """The analysis of a shipped spec (with the comparisons, where the common-V search runs) and its JSON."""
    analysis = run_analysis(load_spec(SPECS / f"{name}.yaml"), Options(points=300, compare=True))
    out = tmp.mktemp(name) / "c.json"
    out.write_text(analysis.certificate.model_dump_json(by_alias=True))
    return analysis, out


@pytest.fixture(scope="module")
def three_mode(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, Path]:
    return _analysed("cascade_three_mode", tmp_path_factory)


def test_three_mode_cascade_is_certified_for_every_switching_signal(three_mode: tuple[object, Path]) -> None:
    analysis, _ = three_mode
    cert = analysis.certificate  # type: ignore[attr-defined]
    d = cert.dwell
    assert d is not None and d.common and d.mdt == 0.0 and d.adt == 0.0
    assert d.mdt_lower is None and d.adt_lower is None
    assert cert.tau_a_bound_n0 == 0.0  # the spec declares N0 = 1
    assert cert.guarantee.startswith("every switching signal, whatever its dwell times")
    model = analysis.model  # type: ignore[attr-defined]
    nc = model.n_c
    for blk in d.mdt_blocks:
        lo, hi = blk.states
        P = np.array(blk.P[0])
        assert all(np.array_equal(np.array(p), P) for p in blk.P)
        for m in model.modes:
            Acal = np.block([[m.A, m.B], [np.zeros((m.F.shape[0], nc)), m.F]])[lo:hi, lo:hi]
            assert np.linalg.eigvalsh(Acal.T @ P + P @ Acal).max() < 0


def test_verify_rejects_a_tampered_common_certificate(three_mode: tuple[object, Path], tmp_path: Path) -> None:
    _, path = three_mode
    code, out, _ = run_verify(path, SPECS / "cascade_three_mode.yaml")
    assert code == 0 and "common quadratic Lyapunov function" in out
    data = json.loads(path.read_text())
    blk = data["dwell"]["mdt_blocks"][0]
    blk["P"][1] = (np.array(blk["P"][1]) * (1 + 1e-3)).tolist()  # no longer one matrix
    data["dwell"]["adt_blocks"][0] = blk
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    assert run_verify(bad, SPECS / "cascade_three_mode.yaml")[0] == 1
    data = json.loads(path.read_text())
    data["dwell"]["mdt_blocks"][0]["P"] = [(-np.array(p)).tolist() for p in data["dwell"]["mdt_blocks"][0]["P"]]
    data["dwell"]["adt_blocks"] = data["dwell"]["mdt_blocks"]
    bad.write_text(json.dumps(data))
    assert run_verify(bad, SPECS / "cascade_three_mode.yaml")[0] == 1


def _fields() -> dict[str, tuple[object, object]]:
    """specs/cascade_nonlinear.yaml's f_c(x, e = 0) and f_o(e, d = 0), written out here from the spec's text."""
    sat = lambda v: np.clip(v, -1.0, 1.0)  # noqa: E731
    return {
        "tanh_spring": (lambda x: np.array([x[1], -x[0] - x[1] - 0.5 * np.tanh(x[0])]),
                        lambda e: np.array([-2 * e[0] + 0.5 * sat(e[0])])),
        "sin_coupling": (lambda x: np.array([-x[0] + 0.5 * np.sin(x[1]), -2 * x[1]]),
                         lambda e: np.array([-e[0]])),
    }


def test_nonlinear_cascade_common_P_decreases_along_the_true_field() -> None:
    analysis = run_analysis(load_spec(SPECS / "cascade_nonlinear.yaml"), Options(points=300, compare=True))
    cert = analysis.certificate
    d = cert.dwell
    assert d is not None and d.common and [b.states for b in d.mdt_blocks] == [[0, 2], [2, 3]]
    # an inclusion's claim is about the unforced cascade: it does not replace the spec's ISS bound
    assert cert.tau_a_bound_n0 is None
    Px, Pe = (np.array(b.P[0]) for b in d.mdt_blocks)
    rng = np.random.default_rng(3)
    for fx, fe in _fields().values():
        for _ in range(500):
            scale = rng.choice([1e-3, 1.0, 30.0])
            x, e = rng.normal(size=2) * scale, rng.normal(size=1) * scale
            assert 2 * x @ Px @ fx(x) < 0
            assert 2 * e @ Pe @ fe(e) < 0


def test_double_integrator_event_rule_common_S_along_fast_switching() -> None:
    loaded = load_spec(SPECS / "sampled_double_integrator.yaml")
    analysis = run_analysis(loaded, Options(points=300, compare=True))
    cert = analysis.certificate
    smp = cert.sampling
    assert smp is not None and smp.mdt is not None and smp.mdt.T == 0.0
    X = np.array(smp.mdt.X[0][0])
    assert all(np.array_equal(np.array(Xp[0]), X) for Xp in smp.mdt.X)
    # dwells far below every bound certgen states for this rule (1.3 s): only the common S covers them
    res = simulate(loaded, cert, SimOptions(tau_a=0.05, n0=1, t_final=3.0, switching="random",
                                            origin_tol=1e-6))
    n = analysis.model.n_c
    x = res.data[:, [res.columns.index(f"x{i + 1}") for i in range(n)]]
    z = res.data[:, [res.columns.index(f"z{i + 1}") for i in range(n)]]
    v = np.hstack([x, z - x])
    S = np.einsum("ni,ij,nj->n", v, X, v) + res.col("eta_o") + res.col("eta_c")
    assert sum(ev.kind == "switch" for ev in res.events) >= 20
    rel = (S[1:] - S[:-1]) / S[:-1]
    assert rel.max() <= 1e-6
    assert S[-1] < S[0]


def _regional_fields() -> list[object]:
    """specs/cascade_regional.yaml's unforced modes (d = 0) on z = (x1, x2, e1), written out from the spec's text."""
    return [
        lambda z: np.array([z[1], -z[0] + 0.3 * z[0] ** 3 - z[1] + z[2], -2 * z[2] + 0.5 * z[2] ** 3]),
        lambda z: np.array([-z[0] - z[0] ** 3 + z[1], -2 * z[1] + z[2], -z[2]]),
    ]


def test_regional_common_P_keeps_the_set_under_fast_random_switching(tmp_path: Path) -> None:
    from scipy.integrate import solve_ivp

    spec = SPECS / "cascade_regional.yaml"
    analysis = run_analysis(load_spec(spec), Options(points=300, compare=True))
    d = analysis.certificate.dwell
    assert d is not None and d.common and d.common_level == 1.0 and [b.states for b in d.mdt_blocks] == [[0, 3]]
    P = np.array(d.mdt_blocks[0].P[0])
    box = np.array([1.0, 1.0, 0.5])
    # the set is inside the box and touches it (the level is the largest): semi-axes sqrt((P^-1)_ii)
    reach = np.sqrt(np.diag(np.linalg.inv(P))) / box
    assert reach.max() <= 1 + 1e-9 and reach.max() >= 1 - 1e-6
    fields = _regional_fields()
    rng = np.random.default_rng(7)
    L = np.linalg.cholesky(np.linalg.inv(P))
    for trial in range(12):
        u = rng.normal(size=3)
        z = L @ (u / np.linalg.norm(u))  # on the boundary z'Pz = 1
        V0 = float(z @ P @ z)
        assert V0 == pytest.approx(1.0, rel=1e-9)
        for k in range(60):  # dwells of 0.01-0.1 s, far below any dwell-time bound
            f = fields[(k + trial) % 2]
            sol = solve_ivp(lambda t, y, f=f: f(y), (0.0, rng.uniform(0.01, 0.1)), z, rtol=1e-10, atol=1e-13,
                            dense_output=False, max_step=0.01)
            for zz in sol.y.T:
                assert float(zz @ P @ zz) <= V0 * (1 + 1e-7)
                assert np.all(np.abs(zz) <= box * (1 + 1e-7))
            z = sol.y[:, -1]
            V0 = float(z @ P @ z)
    # verify rejects a level above the box's
    path = tmp_path / "c.json"
    data = json.loads(analysis.certificate.model_dump_json(by_alias=True))
    data["dwell"]["common_level"] = 1.01
    path.write_text(json.dumps(data))
    assert run_verify(path, spec)[0] == 1


def test_family_lower_end_is_a_true_destabilising_signal(tmp_path: Path) -> None:
    """actuator_family: the witnesses at a parameter value, rebuilt here from the spec's text."""
    spec = SPECS / "actuator_family.yaml"
    analysis = run_analysis(load_spec(spec), Options(points=300, compare=True))
    cp = analysis.certificate.constant_parameters
    assert cp is not None and cp.mdt_lower is not None and cp.adt_lower is not None

    def modes(b: float, c: float) -> dict[str, np.ndarray]:
        return {"stiff": np.array([[0.0, 1.0], [-9 * b, -c - 0.6 * b]]),
                "soft": np.array([[0.0, 1.0], [-b, -c - 0.6 * b]])}

    for w in (cp.mdt_lower, cp.adt_lower):
        assert 0.85 <= w.at["b"] <= 1.15 and 0.0 <= w.at["c"] <= 0.4
        A = modes(w.at["b"], w.at["c"])
        M = np.eye(2)
        for m, t in zip(w.modes, w.dwells, strict=True):
            M = sla.expm(A[m] * t) @ M
        assert max(abs(np.linalg.eigvals(M))) > 1
        # below the constant-parameter claim, which covers every N0 (else that claim would be false)
        assert w.bound <= cp.tau_a_bound
    assert min(cp.mdt_lower.dwells) == pytest.approx(cp.mdt_lower.bound, rel=1e-12)
    # the bracket the certificate states is tight to 1.25 at N0 = 1 and 1.18 at N0 = 2 on this family
    assert cp.tau_a_bound / cp.mdt_lower.bound <= 1.3 and cp.tau_a_bound / cp.adt_lower.bound <= 1.2
    path = tmp_path / "c.json"
    data = json.loads(analysis.certificate.model_dump_json(by_alias=True))
    good = json.dumps(data)
    path.write_text(good)
    assert run_verify(path, spec)[0] == 0
    for change in ({"b": 2.0, "c": 0.0}, {"b": 1.15, "c": 0.4}):  # outside the box; inside, where it decays
        data = json.loads(good)
        data["constant_parameters"]["mdt_lower"]["at"] = change
        path.write_text(json.dumps(data))
        code, out, _ = run_verify(path, spec)
        assert code == 1 and any(line.startswith("failed") and "family lower end (MDT)" in line
                                 for line in out.splitlines())


def test_regional_sampled_event_rule_common_S_decreases_on_its_set(tmp_path: Path) -> None:
    """sampled_regional: one S for both modes, from {S <= level} inside the box; dS/dt recomputed here along the
    true loop (plant, observer and controller written out from the spec's text) at random flow-set points."""
    spec = SPECS / "sampled_regional.yaml"
    analysis = run_analysis(load_spec(spec), Options(points=300, compare=True))
    smp = analysis.certificate.sampling
    assert smp is not None and smp.mdt is not None and smp.mdt.T == 0.0 and smp.mdt.level is not None
    X, level, rate = np.array(smp.mdt.X[0][0]), smp.mdt.level, smp.mdt.rate
    filt = {m.name: m for m in smp.modes}

    def field(mode: str, x: np.ndarray, z: np.ndarray, yd: float, zd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if mode == "cubic":
            u = -zd[0] - 2 * zd[1]
            xdot = np.array([x[1], -x[0] + 0.2 * x[0] ** 3 + u])
            zdot = np.array([z[1] + 3 * (yd - z[0]), -z[0] + 0.2 * yd ** 3 + u + 2 * (yd - z[0])])
        else:
            u = -(zd[0] + 2 * zd[1])
            xdot = np.array([x[1], -x[0] + u])
            zdot = np.array([z[1], -z[0] + u]) + np.array([3.0, 2.0]) * (yd - z[0])
        return xdot, zdot

    rng = np.random.default_rng(11)
    worst = -np.inf
    for _ in range(3000):
        mode = rng.choice(["cubic", "linear"])
        f = filt[mode]
        x, e = rng.normal(size=2), rng.normal(size=2)
        eo, ec = rng.exponential(size=2)
        dy = rng.uniform(-1, 1) * f.mu_o * np.sqrt(eo)  # on the flow set: |d| <= mu sqrt(eta)
        dz = rng.uniform(-1, 1, size=2) / np.sqrt(2) * f.mu_c * np.sqrt(ec)
        v = np.concatenate([x, e])
        S = v @ X @ v + eo + ec
        k = rng.uniform(0.01, 1.0) * level / S  # scale the whole point into the set (S is homogeneous of degree 2)
        x, e, eo, ec, dy, dz = x * np.sqrt(k), e * np.sqrt(k), eo * k, ec * k, dy * np.sqrt(k), dz * np.sqrt(k)
        z = x + e
        xdot, zdot = field(mode, x, z, x[0] + dy, z + dz)
        v, vdot = np.concatenate([x, e]), np.concatenate([xdot, zdot - xdot])
        eo_dot = -f.beta_o * eo + f.rho_o * x[0] ** 2 + f.gamma_o * dy ** 2
        ec_dot = -f.beta_c * ec + f.rho_c * (z @ z) / 4 + f.gamma_c * (dz @ dz)
        S = v @ X @ v + eo + ec
        assert S <= level * (1 + 1e-12)
        assert abs(x).max() <= 1 and abs(e).max() <= 0.5 and abs(dy) <= 0.2 and abs(dz).max() <= 0.2
        worst = max(worst, (2 * v @ X @ vdot + eo_dot + ec_dot) / S)
    assert worst <= -rate * (1 - 1e-6)
    data = json.loads(analysis.certificate.model_dump_json(by_alias=True))
    path = tmp_path / "c.json"
    path.write_text(json.dumps(data))
    assert run_verify(path, spec)[0] == 0
    data["sampling"]["mdt"]["level"] = 1.5 * level  # outside the box
    path.write_text(json.dumps(data))
    code, out, _ = run_verify(path, spec)
    assert code == 1 and "every switching signal" in out


def test_a_region_does_not_make_linear_claims_regional() -> None:
    """Linear modes are global whatever the region: their brackets stay global (the region bounds only the
    nonlinear enclosures' validity)."""
    import yaml

    from certgen.spec.load import load_data

    for stem, common in (("cascade_three_mode", True), ("cascade_two_mode", False)):
        data = yaml.safe_load((SPECS / f"{stem}.yaml").read_text())
        data["region"] = {"box": {"x1": [-1, 1]}, "disturbance": 0.0}
        d = run_analysis(load_data(data), Options(points=300, compare=True)).certificate.dwell
        assert d is not None and d.common is common and d.common_level is None
        if not common:
            assert d.mdt is not None and d.mdt_lower is not None and d.mdt >= d.mdt_lower.bound


def _monomials(x: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """The lifted coordinates of a 2-state x written out here, not with certgen's lift: one per monomial
    x1^(d-j) x2^j (j = 0..d, the order of itertools.combinations_with_replacement), scaled by the square root of
    its number of orderings C(d, j), so that |z| = |x|^d; and their Jacobian dz/dx (rows: monomials)."""
    from math import comb

    z, dz = [], []
    for j in range(d + 1):
        s = comb(d, j) ** 0.5
        z.append(s * x[0] ** (d - j) * x[1] ** j)
        dz.append([s * (d - j) * x[0] ** max(d - j - 1, 0) * x[1] ** j if d - j else 0.0,
                   s * j * x[0] ** (d - j) * x[1] ** max(j - 1, 0) if j else 0.0])
    return np.array(z), np.array(dz)


def _msd(k: float, c: float) -> list[np.ndarray]:
    """specs/msd_family.yaml's soft and stiff modes at (k, c), m = 1, written from the spec's formulas."""
    return [np.array([[0.0, 1.0], [-k, -c]]), np.array([[0.0, 1.0], [-4.0 * k, -c]])]


@pytest.fixture(scope="module")
def msd(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, Path]:
    return _analysed("msd_family", tmp_path_factory)


def test_msd_family_polynomial_V_decreases_for_every_parameter_and_mode(msd: tuple[object, Path]) -> None:
    """msd_family has no common quadratic V over its box, but a polynomial one (a lift, §D8): V(x) = z'Pz with the
    monomials written out here decreases at the stored rate along both modes at random (k, c) inside the box, not
    only at its vertices; along a run that switches every 0.01-0.3 s with (k, c) drawn afresh for every piece
    (parameters varying in time), V at the piece ends never grows. Tolerance: the rate to 1 % (the stored rate is
    the vertices' worst; interior points can only do better, floating point eigenvalues)."""
    analysis, _ = msd
    d = analysis.certificate.dwell  # type: ignore[attr-defined]
    assert d is not None and d.common and d.mdt == 0.0 and d.adt == 0.0 and d.mdt_lower is None
    blk = next(b for b in d.mdt_blocks if b.states == [0, 2])
    assert blk.degree > 1  # the box has no quadratic one, the test below says so
    assert dwell.common_certificate([[_msd(k, c)[i] for k in (1.5, 3.0) for c in (1.5, 2.5)] for i in (0, 1)]) is None
    P, deg, rate = np.array(blk.P[0]), blk.degree, blk.rate
    assert rate is not None and rate > 0 and np.linalg.eigvalsh(P).min() > 0
    rng = np.random.default_rng(11)
    for _ in range(2000):
        k, c = rng.uniform(1.5, 3.0), rng.uniform(1.5, 2.5)
        x = rng.normal(size=2)
        z, dz = _monomials(x, deg)
        V = z @ P @ z
        for A in _msd(k, c):
            assert 2 * z @ P @ dz @ (A @ x) <= -0.99 * rate * V
    # the guarantee's estimate for every switching signal, |x(t)| <= kappa e^(-lambda t) |x(0)|
    import re

    m = re.search(r"\|x\(t\)\| <= ([0-9.e+-]+) e\^\(-([0-9.e+-]+) t\) \|x\(0\)\|",
                  analysis.certificate.guarantee)  # type: ignore[attr-defined]
    assert m is not None
    kappa, lam = float(m.group(1)), float(m.group(2))
    x = np.array([1.0, 0.0])
    V0 = float(_monomials(x, deg)[0] @ P @ _monomials(x, deg)[0])
    grew, t, worst = 0, 0.0, 0.0
    for piece in range(400):
        k, c = rng.uniform(1.5, 3.0), rng.uniform(1.5, 2.5)
        dwell_t = rng.uniform(0.01, 0.3)
        for s in np.linspace(dwell_t / 4, dwell_t, 4):  # the estimate between switches too
            xs = sla.expm(_msd(k, c)[piece % 2] * s) @ x
            worst = max(worst, np.linalg.norm(xs) / (kappa * np.exp(-lam * (t + s))))
        x, t = sla.expm(_msd(k, c)[piece % 2] * dwell_t) @ x, t + dwell_t
        z = _monomials(x, deg)[0]
        V1 = float(z @ P @ z)
        grew += V1 > V0 * (1 + 1e-9)
        V0 = V1
    assert grew == 0 and V0 < 1e-6  # and it went somewhere: 400 pieces of about 0.15 s at a rate > 0
    assert 0.05 < worst <= 1.0, worst  # |x(0)| = 1; the lower end: the estimate is not vacuous here


def test_no_lift_gives_a_common_V_where_switching_destabilises() -> None:
    """Briat's pair 1 has a destabilising signal (above), so no lift certgen tries may return a common V."""
    blocks = [([[A] for A in PAIR1], {}, (0, 2))]
    assert dwell.common_blocks(blocks) is None
    for deg in dwell.lift_degrees(2, dwell.MAX_LIFT_DIM, dwell.COMMON_LIFTS):
        assert dwell.common_certificate([[A] for A in PAIR1], None, deg) is None


def test_verify_rejects_a_tampered_polynomial_common_certificate(msd: tuple[object, Path], tmp_path: Path) -> None:
    _, path = msd
    spec = SPECS / "msd_family.yaml"
    code, out, _ = run_verify(path, spec)
    assert code == 0 and "polynomial Lyapunov function" in out
    assert "proved      [exact] dwell: common degree-10 polynomial" in out  # the exact proof went through
    good = json.loads(path.read_text())
    i = next(j for j, b in enumerate(good["dwell"]["mdt_blocks"]) if b["degree"] > 1)
    bad = tmp_path / "bad.json"
    for tamper in ("degree", "identity", "lower lift"):
        data = json.loads(path.read_text())
        blk = data["dwell"]["mdt_blocks"][i]
        n = len(blk["P"][0])
        if tamper == "degree":
            blk["degree"] += 1  # P's size no longer matches the lift
        elif tamper == "identity":
            blk["P"] = [np.eye(n).tolist()] * len(blk["P"])  # |x|^(2 degree), which the oscillating modes raise
        else:
            blk["degree"], blk["P"] = 1, [np.eye(2).tolist()] * len(blk["P"])
        data["dwell"]["adt_blocks"] = data["dwell"]["mdt_blocks"]
        bad.write_text(json.dumps(data))
        assert run_verify(bad, spec)[0] == 1, tamper


def test_the_exact_monomial_maps_match_the_flow_and_the_jump() -> None:
    """The exact maps behind verify's proof (rational arithmetic): d/dt m(x) = A_m m(x) along x' = Ax, by a central
    difference along expm(A t) x, and m(Jx) = J_m m(x), at random x, for degree 3 on three states. Tolerance: 1e-6
    relative (the difference's truncation), 1e-12 for the jump (rounding only)."""
    rng = np.random.default_rng(5)
    A, J = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    exps = dwell._exponents(3, 3)
    Am = np.array(dwell._monomial_flow([[float(v) for v in r] for r in A], exps), dtype=float)
    Jm = np.array(dwell._monomial_jump([[float(v) for v in r] for r in J], exps), dtype=float)

    def m(x: np.ndarray) -> np.ndarray:
        return np.array([np.prod(x ** np.array(e)) for e in exps])

    for _ in range(20):
        x = rng.normal(size=3)
        h = 1e-5
        fd = (m(sla.expm(A * h) @ x) - m(sla.expm(-A * h) @ x)) / (2 * h)
        assert np.allclose(fd, Am @ m(x), rtol=1e-6, atol=1e-6 * np.abs(fd).max())
        assert np.allclose(m(J @ x), Jm @ m(x), rtol=1e-12, atol=1e-12 * np.abs(Jm @ m(x)).max())


def test_the_exact_proof_of_a_common_V_refuses_what_is_false(msd: tuple[object, Path]) -> None:
    """dwell.common_proof (what verify reports as proved): it proves a common P with a shrinking jump and the
    polynomial V of msd_family, and refuses a growing jump, a rate twice the stored one, and |x|^10 for V."""
    A1 = np.array([[-1.0, 0.5], [0.0, -2.0]])
    A2 = np.array([[-1.5, 0.0], [0.3, -1.0]])
    jumps = {(0, 1): 0.5 * np.eye(2), (1, 0): np.eye(2)}
    c = dwell.common_certificate([[A1], [A2]], jumps)
    assert c is not None
    assert dwell.common_proof([[A1], [A2]], jumps, c.P, 1, c.a)[0]
    ok, why = dwell.common_proof([[A1], [A2]], {(0, 1): 1.5 * np.eye(2)}, c.P, 1, c.a)
    assert not ok and "jump" in why
    analysis, _ = msd
    model = analysis.model  # type: ignore[attr-defined]
    blocks = dwell.vertex_blocks(model)
    assert blocks is not None
    d = analysis.certificate.dwell  # type: ignore[attr-defined]
    for (verts, Js, _), blk in zip(blocks, d.mdt_blocks, strict=True):
        P = np.array(blk.P[0])
        assert dwell.common_proof(verts, Js, P, blk.degree, blk.rate)[0]
        if blk.degree > 1:
            ok, why = dwell.common_proof(verts, Js, P, blk.degree, 2 * blk.rate)
            assert not ok and "decrease" in why
            assert not dwell.common_proof(verts, Js, np.eye(P.shape[0]), blk.degree, 1e-6)[0]


_ONE_STATE = """certgen: 1
name: {name}
kind: cascade
dwell: {{N0: 1}}
{design}modes:
  - name: left
    A: [[-1.0]]
    B: [[0.0]]
    F: [[-1.0]]
    G: [[1.0]]
  - name: right
    A: [[-1.0]]
    B: [[0.0]]
    F: [[-1.0]]
    G: [[1.0]]
jumps:
  - from: left
    to: right
{jump}
  - from: right
    to: left
{jump}
"""


def test_no_claim_for_every_switching_signal_where_jumps_pile_up(tmp_path: Path) -> None:
    """A review's counterexamples (each diagonal block alone has a common V): with x+ = x + e at every switch
    (J_xe != 0) the state after N switches in one second is e^-1 (x0 + N e0), unbounded in N, so no claim for every
    switching signal may be made per block; with e+ = e + d (jumps that carry d) GUES of the unforced cascade holds
    but not ISS from d (N switches add N d)."""
    xe = tmp_path / "xe.yaml"
    xe.write_text(_ONE_STATE.format(name="xe", design="", jump="    J_c: [[1.0, 1.0]]"))
    cert = run_analysis(load_spec(xe), Options(points=300, compare=True)).certificate
    assert cert.dwell is None or not cert.dwell.common
    assert "every switching signal, whatever its dwell times" not in cert.guarantee
    # the independent count: x after N switches in [0, 1] (e0 = 1, x0 = 0), by the spec's maps written out here
    for N in (10, 100, 1000):
        x, e = 0.0, 1.0
        for _ in range(N):
            x, e = np.exp(-1.0 / N) * x, np.exp(-1.0 / N) * e
            x = x + e
        assert x > 0.3 * N  # e^-1 N, up to the first dwell
    jd = tmp_path / "jd.yaml"
    jd.write_text(_ONE_STATE.format(name="jd", design="design: {epsilon: 0.1}\n",
                                    jump="    J_o: [[1.0]]\n    J_d: [[1.0]]"))
    cert = run_analysis(load_spec(jd), Options(points=300, compare=True)).certificate
    assert cert.dwell is not None and cert.dwell.common
    assert "hence ISS from d" not in cert.guarantee.split("; and ")[0] and cert.tau_a_bound_n0 is None


def test_verify_checks_the_stored_common_rate_and_proves_only_exact_vertices(msd: tuple[object, Path],
                                                                             tmp_path: Path) -> None:
    """The stored rate is what the guarantee's estimate uses: 100 x it must fail verify. A nonlinear mode's
    enclosure is floating-point data, so its common V is passed, not proved, even when the LDL^T goes through."""
    _, path = msd
    data = json.loads(path.read_text())
    for key in ("mdt_blocks", "adt_blocks"):
        data["dwell"][key][0]["rate"] *= 100
    bad = tmp_path / "rate.json"
    bad.write_text(json.dumps(data))
    assert run_verify(bad, SPECS / "msd_family.yaml")[0] == 1
    an = run_analysis(load_spec(SPECS / "cascade_nonlinear.yaml"), Options(points=300, compare=True))
    p = tmp_path / "nl.json"
    p.write_text(an.certificate.model_dump_json(by_alias=True))
    code, text, _ = run_verify(p, SPECS / "cascade_nonlinear.yaml")
    assert code == 0
    lines = [ln for ln in text.splitlines() if "dwell: common" in ln]
    assert lines and all(ln.startswith("passed") and "not proved" in ln for ln in lines)


def test_the_coupled_cascade_estimate_holds_under_fast_random_switching(three_mode: tuple[object, Path]) -> None:
    """cascade_three_mode (B != 0): the guarantee's |(x, e)(t)| <= K e^(-l t) |(x, e)(0)| for every switching signal,
    checked along 30 runs of random switching every 0.005-0.5 s from random unit states, by exact matrix
    exponentials of the stacked modes [[A, B], [0, F]] (jumps: the identity, as the spec declares none); the
    estimate must hold at every sample and not be vacuous (some run reaches a tenth of it)."""
    import re

    analysis, _ = three_mode
    cert = analysis.certificate  # type: ignore[attr-defined]
    m = re.search(r"\|\(x, e\)\(t\)\| <= ([0-9.e+-]+) e\^\(-([0-9.e+-]+) t\) \|\(x, e\)\(0\)\|", cert.guarantee)
    assert m is not None, cert.guarantee
    K, lam = float(m.group(1)), float(m.group(2))
    model = analysis.model  # type: ignore[attr-defined]
    nc = model.n_c
    stacks = [np.block([[md.A, md.B], [np.zeros((md.F.shape[0], nc)), md.F]]) for md in model.modes]
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(30):
        z = rng.normal(size=stacks[0].shape[0])
        z /= np.linalg.norm(z)
        t, mode = 0.0, 0
        for _ in range(60):
            dwell_t = rng.uniform(0.005, 0.5)
            for s in (0.5 * dwell_t, dwell_t):
                worst = max(worst, float(np.linalg.norm(sla.expm(stacks[mode] * s) @ z)) / (K * np.exp(-lam * (t + s))))
            z, t = sla.expm(stacks[mode] * dwell_t) @ z, t + dwell_t
            mode = int(rng.integers(len(stacks)))
    assert 0.1 < worst <= 1.0, worst
