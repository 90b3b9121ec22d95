"""The parameter-dependent V_p(theta) of a family (certgen.bounds.family_pdl, docs/derivations.md §11):
the affine form read from the spec against the spec's formulas written out here, the certificate re-checked
at the box's vertices and at random and locally worst interior points with scipy, a family that is unstable
inside its box (stable at its vertices) refused, and the bound compared with each vertex's own bound and with the
common-V certificate."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.optimize as so

from certgen.bounds import dwell
from certgen.bounds.family_pdl import AffineFamily, PdlBound, affine_family, pdl_bound, verify_pdl
from certgen.numeric import fmt_up
from certgen.pipeline import Options
from certgen.pipeline.api import run_analysis
from certgen.spec.load import load_spec
from tests.helpers import SPECS

FAMILY = SPECS / "msd_family.yaml"
TOL = 1e-9  # relative, on the rate and the gain recomputed from the same matrices


def _msd(theta: dict[str, float]) -> list[np.ndarray]:
    """msd_family.yaml's two modes at (k, c), m = 1, written from the spec's formulas."""
    k, c = theta["k"], theta["c"]
    return [np.array([[0.0, 1.0], [-k, -c]]), np.array([[0.0, 1.0], [-4 * k, -c]])]


@pytest.fixture(scope="module")
def msd() -> tuple[AffineFamily, PdlBound]:
    fam = affine_family(load_spec(FAMILY))
    assert isinstance(fam, AffineFamily)
    res = pdl_bound(fam)
    assert res is not None
    return fam, res


def _rate_gain(res: PdlBound, fam: AffineFamily, As: list[np.ndarray], theta: tuple[float, ...]) -> tuple[float,
                                                                                                          float]:
    Ps = [res.P0[p] + sum(t * V for t, V in zip(theta, res.Pi[p], strict=True)) for p in range(len(As))]
    for P in Ps:
        assert np.linalg.eigvalsh(P)[0] > 0
    a = min(float(sla.eigh(-(A.T @ P + P @ A), P, eigvals_only=True)[0]) for A, P in zip(As, Ps, strict=True))
    chi = max(float(sla.eigh(J.T @ Ps[q] @ J, Ps[p], eigvals_only=True)[-1]) for (p, q), J in fam.J.items())
    return a, chi


def test_the_affine_form_is_the_specs_matrices(msd: tuple[AffineFamily, PdlBound]) -> None:
    fam, _ = msd
    assert fam.names == ("c", "k")
    rng = np.random.default_rng(3)
    for _ in range(20):
        th = tuple(lo + (hi - lo) * rng.random() for lo, hi in fam.box)
        for p, A in enumerate(_msd(dict(zip(fam.names, th, strict=True)))):
            assert np.allclose(fam.A(p, th), A, rtol=0, atol=1e-13)


def test_the_certificate_holds_at_the_vertices_and_at_random_and_worst_points(msd: tuple[AffineFamily,
                                                                                             PdlBound]) -> None:
    fam, res = msd
    assert 0 <= res.curvature_slack < res.a  # the charge costs less than the whole rate
    rng = np.random.default_rng(11)
    points = fam.corners() + [tuple(lo + (hi - lo) * rng.random() for lo, hi in fam.box) for _ in range(50)]

    def worst_rate(th: np.ndarray) -> float:
        th_t = tuple(float(np.clip(v, lo, hi)) for v, (lo, hi) in zip(th, fam.box, strict=True))
        return _rate_gain(res, fam, _msd(dict(zip(fam.names, th_t, strict=True))), th_t)[0]

    # a local search for the interior point of smallest rate, from the centre
    opt = so.minimize(worst_rate, np.array([0.5 * (lo + hi) for lo, hi in fam.box]), method="Nelder-Mead",
                      options={"xatol": 1e-6, "fatol": 1e-12})
    points.append(tuple(float(np.clip(v, lo, hi)) for v, (lo, hi) in zip(opt.x, fam.box, strict=True)))
    for th in points:
        a, chi = _rate_gain(res, fam, _msd(dict(zip(fam.names, th, strict=True))), th)
        assert a >= res.a * (1 - TOL), (th, a, res.a)
        assert chi <= res.chi * (1 + TOL), (th, chi, res.chi)
    assert res.tau_a_bound == pytest.approx(math.log(res.chi) / res.a, rel=1e-15)


def test_the_bound_is_within_the_issues_factor_of_the_worst_vertexs_own_bound(msd: tuple[AffineFamily,
                                                                                          PdlBound]) -> None:
    """Restricted to one parameter value, P(theta) is an admissible V for that value alone, so the family's bound
    is at least each vertex's own (Hespanha & Morse with quadratic V_p, dwell.adt_certificate; 1 % for the two
    searches' resolution), and, the point of a parameter-dependent V, at most 1.5 x the worst of them (#18;
    the common V_p of the certificate is 2.4 x). (No destabilising switching signal of these modes is known:
    dwell.adt_lower_bound finds none at the vertices, so the bracket has no lower end.)"""
    fam, res = msd
    own = [dwell.adt_certificate(_msd(dict(zip(fam.names, th, strict=True)))).T for th in fam.corners()]
    assert all(math.isfinite(t) for t in own)
    assert res.tau_a_bound >= 0.99 * max(own), (res.tau_a_bound, own)
    assert res.tau_a_bound <= 1.5 * max(own), (res.tau_a_bound, own)


def test_a_family_unstable_inside_its_box_is_not_certified() -> None:
    """A(theta) = (1 - theta) A1 + theta A2 is Hurwitz at theta = 0 and 1 and not at 1/2: sound vertex checks
    cannot certify it, whatever the solver returns."""
    A1, A2 = np.array([[-1.0, 10.0], [0.0, -1.0]]), np.array([[-1.0, 0.0], [10.0, -1.0]])
    assert max(np.linalg.eigvals(0.5 * (A1 + A2)).real) > 0
    eye = np.eye(2)
    fam = AffineFamily(("t",), ((0.0, 1.0),), (A1, A1), ((A2 - A1,), (A2 - A1,)), {(0, 1): eye, (1, 0): eye})
    assert pdl_bound(fam) is None
    # nor can any P0, P1 pass the verification: a constant P, and the one that makes each vertex decay
    assert verify_pdl(fam, [eye, eye], [[0 * eye], [0 * eye]]) is None
    P0 = sla.solve_continuous_lyapunov(A1.T, -eye)
    P1 = sla.solve_continuous_lyapunov(A2.T, -eye) - P0
    assert verify_pdl(fam, [P0, P0], [[P1], [P1]]) is None


def test_the_analysis_lists_the_bound_below_the_common_v_certificate() -> None:
    """With the comparisons (and only then: validate and sweep analyse without them, and the search costs about 50
    SDP solves) the certificate carries the claim, its bounds entry and its guarantee clause. On actuator_family:
    msd_family has one Lyapunov function for every mode and box vertex, which leaves the claim nothing to add
    (the next test)."""
    spec = SPECS / "actuator_family.yaml"
    an = run_analysis(load_spec(spec), Options(points=500, compare=True))
    cert = an.certificate
    assert run_analysis(load_spec(spec), Options(points=500, compare=False)).certificate.constant_parameters is None
    entries = [b for b in cert.bounds if "parameter-dependent" in b.construction]
    assert len(entries) == 1 and entries[0].status == "passed" and entries[0].tau_a_bound is not None
    fam = affine_family(load_spec(spec))
    assert isinstance(fam, AffineFamily)
    res = pdl_bound(fam)
    assert res is not None and entries[0].tau_a_bound == res.tau_a_bound
    # the common V_p is one admissible P(theta) (P_pi = 0); the block construction and the added stage make the
    # certificate's search a different one, so only the order is asserted
    assert cert.tau_a_bound is not None and res.tau_a_bound < cert.tau_a_bound
    assert "CONSTANT parameters only" in entries[0].construction
    claim = cert.constant_parameters
    assert claim is not None and claim.tau_a_bound == res.tau_a_bound and claim.states == "x"
    assert f"tau_a > {fmt_up(res.tau_a_bound)}" in cert.guarantee and "constant parameters" in cert.guarantee

    from certgen.check.verify import verify_certificate

    def claims(c: object) -> list[object]:
        return [x for x in verify_certificate(c, an.loaded, an.model).claims  # type: ignore[arg-type]
                if x.where == "constant parameters"]

    good = claims(cert)
    # the box, the bound, and the two destabilising signals of the lower end (MDT, ADT at N0 = 2)
    assert len(good) == 4 and all(x.status in ("proved", "passed") for x in good)
    # a claimed gain below what the matrices give, or a bound below theirs, is refused
    for upd in ({"chi": claim.chi * 0.99}, {"tau_a_bound": claim.tau_a_bound * 0.99},
                {"P0": [[[2 * v for v in r] for r in P] for P in claim.P0]}):
        bad = cert.model_copy(update={"constant_parameters": claim.model_copy(update=upd)})
        assert any(x.status == "failed" for x in claims(bad)), upd


def test_a_common_v_for_every_switching_signal_supersedes_the_constant_parameter_claim() -> None:
    """msd_family: one polynomial Lyapunov function for both modes at every vertex of the box (docs/dwell_time.md
    §D8) covers every switching signal and every parameter trajectory, so no dwell bound for constant parameters is
    computed or stated, and the family's bracket is closed at 0 (tests/test_common_lyapunov.py re-checks V)."""
    cert = run_analysis(load_spec(FAMILY), Options(points=500, compare=True)).certificate
    assert cert.dwell is not None and cert.dwell.common and cert.dwell.mdt == 0.0 and cert.dwell.adt == 0.0
    assert cert.constant_parameters is None and cert.tau_a_bound_n0 == 0.0
    assert not [b for b in cert.bounds if "parameter-dependent" in b.construction]
    assert "constant parameters" not in cert.guarantee and "every switching signal, whatever" in cert.guarantee


def test_where_no_common_v_exists_the_constant_parameter_claim_remains(tmp_path: Path) -> None:
    """actuator_family at +-30 % actuator gain: no V_p common to the box (a gain varying in time can resonate the
    stiff loop), so the certificate is not certified (exit 1), but the claim for constant parameters holds, and
    it re-checks at random points of the box from the spec's formulas written out here."""
    text = (SPECS / "actuator_family.yaml").read_text().replace("range: [0.85, 1.15]", "range: [0.7, 1.3]")
    spec = tmp_path / "wide.yaml"
    spec.write_text(text)
    loaded = load_spec(spec)
    cert = run_analysis(loaded, Options(points=500, compare=False)).certificate
    assert cert.verdict == "not-certified"
    # the claim itself (computed with the comparisons in an analysis), from the same functions
    fam = affine_family(loaded)
    assert isinstance(fam, AffineFamily) and fam.names == ("b", "c") and fam.box == ((0.7, 1.3), (0.0, 0.4))
    claim = pdl_bound(fam)
    assert claim is not None
    rng = np.random.default_rng(5)
    P0 = claim.P0
    for _ in range(30):
        b, c = 0.7 + 0.6 * rng.random(), 0.4 * rng.random()
        As = [np.array([[0.0, 1.0], [-9 * b, -c - 0.6 * b]]), np.array([[0.0, 1.0], [-b, -c - 0.6 * b]])]
        Ps = [P0[p] + b * claim.Pi[p][0] + c * claim.Pi[p][1] for p in range(2)]
        a = min(float(sla.eigh(-(A.T @ P + P @ A), P, eigvals_only=True)[0]) for A, P in zip(As, Ps, strict=True))
        chi = max(float(sla.eigh(Ps[q], Ps[p], eigvals_only=True)[-1]) for p, q in ((0, 1), (1, 0)))
        assert a >= claim.a * (1 - TOL) and chi <= claim.chi * (1 + TOL), (b, c, a, chi)
