"""certgen.check.falsify: local search (IPOPT) for violations of a claim margin(w) >= 0 beyond the grid.

Closed forms used below: on the circle |w| = r, w1^2 + w2^2 - 2c |w1| |w2| has the minimum (1 - c) r^2
(at |w1| = |w2|), so its normalised minimum is 1 - c. With the flow-set constraint |d_y| <= mu s_o the
synthetic claim of test_constraints_keep_the_search_in_the_flow_set has the normalised minimum
1 - (1 + k / mu^2) mu^2 / (1 + mu^2) (derived in that test). Tolerances: 1e-6 on these minima (IPOPT's
tolerance is 1e-8 on the scaled problem); witnesses are re-evaluated in numpy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from certgen.check.falsify import falsify, falsify_check, flow_set_constraints, worst_points


def kinked(c: float):
    """w1^2 + w2^2 - 2c |w1| |w2| (true for c <= 1, false for c > 1; kinks on the axes)."""

    def margin(w):
        import casadi as ca

        return w[0] ** 2 + w[1] ** 2 - 2 * c * ca.fabs(w[0]) * ca.fabs(w[1])

    return margin


def kinked_np(c: float, w: np.ndarray) -> float:
    return float(w[0] ** 2 + w[1] ** 2 - 2 * c * abs(w[0]) * abs(w[1]))


def test_finds_a_violation_from_a_start_where_the_margin_is_still_positive() -> None:
    w0 = np.array([1.0, 0.6])
    start = kinked_np(1.05, w0) / float(w0 @ w0)
    assert 0 < start < 0.1  # the grid would call this point fine
    worst, wit = falsify(kinked(1.05), ["w1", "w2"], w0[None, :])
    assert worst == pytest.approx(1 - 1.05, abs=1e-6)
    # the witness, in numpy: on the start's circle, violating, and attaining the reported margin
    assert float(wit @ wit) == pytest.approx(float(w0 @ w0), rel=1e-6)
    assert kinked_np(1.05, wit) / float(wit @ wit) == pytest.approx(worst, rel=1e-12)
    assert kinked_np(1.05, wit) < 0


def test_check_form_of_a_violation() -> None:
    chk = falsify_check("synthetic", "m", kinked(1.05), ["w1", "w2"], np.array([[1.0, 0.6], [3.0, -0.5]]))
    assert chk.method == "falsify" and chk.status == "failed" and chk.points == 2
    assert chk.witness is not None and set(chk.witness) == {"w1", "w2"}
    w = np.array([chk.witness["w1"], chk.witness["w2"]])
    assert kinked_np(1.05, w) / float(w @ w) == pytest.approx(chk.worst_margin, rel=1e-12)
    assert chk.worst_margin < -1e-9


@pytest.mark.parametrize("c", [0.0, 0.5, 0.95, 1.0])
def test_true_inequality_stays_passed_and_never_above_the_start(c: float) -> None:
    rng = np.random.default_rng(0)
    starts = rng.standard_normal((8, 2)) * 10 ** rng.uniform(-3, 3, (8, 1))
    lowest_start = min(kinked_np(c, s) / float(s @ s) for s in starts)
    chk = falsify_check("true claim", "m", kinked(c), ["w1", "w2"], starts)
    assert chk.status == "passed" and chk.witness is None
    assert chk.points == 5  # max_starts
    assert chk.worst_margin <= lowest_start + 1e-15
    assert chk.worst_margin >= (1 - c) - 1e-9  # the true minimum: no false alarm
    assert chk.worst_margin == pytest.approx(1 - c, abs=1e-6)  # and the search reaches it


def test_constraints_keep_the_search_in_the_flow_set() -> None:
    """n = ny = 1, w = (x, e, d_y, d_z, s_o, s_c) and margin = |w|^2 - (1 + k/mu^2) d_y^2. On |w| = r
    subject to d_y^2 <= mu^2 s_o^2 the minimum puts everything on (d_y, s_o) with d_y^2 = mu^2 s_o^2,
    so d_y^2 = mu^2 r^2/(1 + mu^2) and the normalised minimum is 1 - (1 + k/mu^2) mu^2/(1 + mu^2);
    without the constraint d_y^2 = r^2 gives -k/mu^2."""
    mu, k = 0.5, 1.2

    def margin(w):
        import casadi as ca

        return ca.sumsqr(w) - (1 + k / mu**2) * w[2] ** 2

    coords = ["x1", "e1", "dy1", "dz1", "sqrt_eta_o", "sqrt_eta_c"]
    cons = flow_set_constraints(1, 1, mu, 0.3)
    w0 = np.array([[0.3, -0.2, 0.1, 0.05, 1.0, 0.4]])  # |d_y| < mu s_o, |d_z| < 0.3 s_c: inside
    r2 = float(w0[0] @ w0[0])
    assert (w0[0] @ w0[0] - (1 + k / mu**2) * w0[0, 2] ** 2) / r2 > 0
    worst, wit = falsify(margin, coords, w0, cons)
    expected = 1 - (1 + k / mu**2) * mu**2 / (1 + mu**2)
    assert expected < 0
    assert worst == pytest.approx(expected, abs=1e-6)
    assert abs(wit[2]) <= mu * wit[4] * (1 + 1e-9) and abs(wit[3]) <= 0.3 * wit[5] * (1 + 1e-9)
    assert wit[4] >= 0 and wit[5] >= 0
    free, _ = falsify(margin, coords, w0)
    assert free == pytest.approx(-k / mu**2, abs=1e-6)


def test_infeasible_starts_are_skipped() -> None:
    def margin(w):
        import casadi as ca

        return ca.sumsqr(w)

    cons = flow_set_constraints(1, 1, 0.5, 0.5)
    outside = np.array([[1.0, 1.0, 5.0, 0.0, 1.0, 1.0]])  # |d_y| = 5 > 0.5 s_o
    worst, wit = falsify(margin, ["a", "b", "c", "d", "e", "f"], outside, cons)
    assert math.isnan(worst) and np.all(np.isnan(wit))


def test_a_solver_failure_keeps_the_best_start() -> None:
    """sqrt(w1 - 0.9) is nan to the left of w1 = 0.9, where IPOPT's steps go: whatever the solver does,
    the result is a real point no worse than the start."""

    def margin(w):
        import casadi as ca

        return 0.01 * ca.sumsqr(w) + ca.sqrt(w[0] - 0.9) - w[1] ** 2

    w0 = np.array([[1.0, 0.0]])
    start = (0.01 + math.sqrt(0.1)) / 1.0
    worst, wit = falsify(margin, ["w1", "w2"], w0)
    assert math.isfinite(worst) and worst <= start + 1e-15
    assert np.all(np.isfinite(wit)) and wit[0] >= 0.9
    assert (0.01 * wit @ wit + math.sqrt(wit[0] - 0.9) - wit[1] ** 2) / float(wit @ wit) == pytest.approx(worst)


def test_worst_points_orders_by_normalised_margin() -> None:
    rng = np.random.default_rng(1)
    pts = rng.standard_normal((300, 2)) * 10 ** rng.uniform(-2, 2, (300, 1))
    pts[0] = 0.0  # no direction: skipped
    got = worst_points(kinked(1.05), pts, 7)
    vals = np.array([kinked_np(1.05, p) / float(p @ p) for p in pts[1:]])
    assert got.shape == (7, 2)
    np.testing.assert_allclose([kinked_np(1.05, p) / float(p @ p) for p in got], np.sort(vals)[:7], rtol=1e-12)


# --- on the paper's flow-set claim ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_flow():
    """The paper's two modes (corrected spec): flow-set margin, coordinates, grid points and thresholds,
    built as certgen.pipeline.sampled.sampled_checks builds them."""
    from certgen.bounds.filters import given_filters
    from certgen.check.sampled import flow_margin_builder, flow_points
    from certgen.model.core import build_model
    from certgen.pipeline.modes import design_modes
    from certgen.spec.load import load_spec
    from tests.helpers import SPECS

    loaded = load_spec(SPECS / "zhang_tanwani_2019.yaml")
    model = build_model(loaded.spec)
    gains = design_modes(loaded, model, "lyapunov", sampled=True).gains
    lam = float(loaded.spec.design.lambda_)
    filters = [given_filters(sm, g, lam) for sm, g in zip(model.sampled, gains, strict=True)]
    rate = min(f.rate for f in filters)
    coords = ["x1", "x2", "e1", "e2", "dy1", "dz1", "dz2", "sqrt_eta_o", "sqrt_eta_c"]
    return [(sm.name, flow_margin_builder(sm, g, f, rate), flow_points(sm, f, 2000, 0), f)
            for sm, g, f in zip(model.sampled, gains, filters, strict=True)], coords


def test_certified_flow_claim_survives_falsification_inside_the_flow_set(paper_flow) -> None:
    modes, coords = paper_flow
    for name, margin, pts, f in modes:
        starts = worst_points(margin, pts, 5)
        chk = falsify_check("flow set", name, margin, coords, starts, flow_set_constraints(2, 1, f.mu_o, f.mu_c))
        assert chk.status == "passed", chk
        from certgen.check.falsify import normalised

        assert chk.worst_margin <= float(normalised(margin, starts).min())
        # outside the flow set (d's unconstrained) the same claim is false: the constraints matter
        free = falsify_check("no flow set", name, margin, coords, starts)
        assert free.status == "failed" and free.witness is not None
        dy = free.witness["dy1"]
        assert abs(dy) > f.mu_o * free.witness["sqrt_eta_o"]
