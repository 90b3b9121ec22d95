"""The warm-started search for the smallest feasible chi (certgen.design.min_bound) against the plain bisection it
replaces: the same float for every threshold and every guess, under a monotone oracle, and fewer oracle calls
when the guess is near (the point of the warm start)."""

from __future__ import annotations

import math

import numpy as np

from certgen.design.min_bound import _ChiGrid, _min_chi_index


def _plain_bisection(feasible, a: float, hi: float, steps: int) -> float | None:  # type: ignore[no-untyped-def]
    """The search as it was before the warm start (written out here, not imported)."""
    if feasible(a, 1.0):
        return 1.0
    if not feasible(a, hi):
        return None
    lo_l, hi_l = 0.0, math.log(hi)
    for _ in range(steps):
        mid = 0.5 * (lo_l + hi_l)
        if feasible(a, math.exp(mid)):
            hi_l = mid
        else:
            lo_l = mid
    return math.exp(hi_l)


def test_warm_search_returns_the_plain_bisections_float_for_every_guess() -> None:
    rng = np.random.default_rng(7)
    for hi, steps in ((1e8, 16), (1e8, 11), (1e12, 16)):
        grid = _ChiGrid(hi, steps)
        # thresholds on ln(chi): below 0 (chi = 1 feasible), inside, above ln(hi) (nothing feasible), and exactly
        # on grid values, where a rounding difference between two ways of computing the grid would show
        ts = [-1.0, 0.0, math.log(hi) + 1.0] + list(rng.uniform(0, math.log(hi), 30))
        ts += [grid.value(int(k)) for k in rng.integers(1, grid.top, 10)]
        for t in ts:
            def feasible(_a: float, chi: float, t: float = t) -> bool:
                return math.log(chi) >= t

            ref = _plain_bisection(feasible, 1.0, hi, steps)
            for guess in [None, 0, grid.top, *rng.integers(0, grid.top + 1, 6)]:
                k = _min_chi_index(feasible, 1.0, grid, None if guess is None else int(guess))
                got = None if k is None else math.exp(grid.value(k))
                assert got == ref, (hi, steps, t, guess, got, ref)


def test_a_near_guess_costs_fewer_solves_than_the_bisection() -> None:
    hi, steps = 1e8, 16
    grid = _ChiGrid(hi, steps)
    t = 0.4 * math.log(hi)
    calls = [0]

    def feasible(_a: float, chi: float) -> bool:
        calls[0] += 1
        return math.log(chi) >= t

    k = _min_chi_index(feasible, 1.0, grid, None)
    assert k is not None and calls[0] == steps + 2
    for off in (0, 1, -1, 5, -20):
        calls[0] = 0
        assert _min_chi_index(feasible, 1.0, grid, k + off) == k
        # a guess within d cells: a probe, a gallop of about log2 d doublings and a bisection of the bracket
        assert calls[0] <= 2 * math.ceil(math.log2(abs(off) + 1)) + 2, (off, calls[0])


def _plain_theta_bisection(feasible, lo0: float, hi0: float, steps: int) -> float:  # type: ignore[no-untyped-def]
    """The largest-threshold search's bisection on ln(theta) as it was before the warm start (written out here):
    -inf when the base floors (lo0) are infeasible; the upper end hi0 is never a candidate."""
    if not feasible(math.exp(lo0)):
        return -math.inf
    lo, hi = lo0, hi0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(math.exp(mid)) else (lo, mid)
    return lo


def test_theta_search_on_the_reversed_grid_returns_the_plain_bisections_float() -> None:
    """certgen.design.min_bound_sampled searches the largest feasible theta as the smallest feasible index of a
    grid whose index 0 is the (never solved) upper end: the same float for every threshold and guess."""
    from certgen.design.min_bound import BisectionGrid, first_feasible_index

    rng = np.random.default_rng(11)
    for lo0, steps in ((math.log(3e-8), 10), (math.log(0.2), 10), (math.log(1e-3), 6)):
        hi0 = 0.0
        grid = BisectionGrid(hi0, lo0, steps)
        ts = [lo0 - 1.0, lo0, hi0, hi0 + 1.0] + list(rng.uniform(lo0, hi0, 30))
        ts += [grid.value(int(k)) for k in rng.integers(0, grid.top + 1, 10)]
        for t in ts:
            def feasible(theta: float, t: float = t) -> bool:  # a larger threshold is harder
                return math.log(theta) <= t

            ref = _plain_theta_bisection(feasible, lo0, hi0, steps)
            for guess in [None, 0, 1, grid.top, *rng.integers(0, grid.top + 1, 6)]:
                j = first_feasible_index(lambda k, g=grid, f=feasible: f(math.exp(g.value(k))), grid.top,
                                         None if guess is None else int(guess), lowest=1)
                got = -math.inf if j is None else grid.value(j)
                assert got == ref, (lo0, steps, t, guess, got, ref)


def test_a_search_step_stopped_by_the_iteration_cap_counts_as_infeasible() -> None:
    """SEARCH_MAX_ITER only ever turns a step into 'failed' (infeasible for the search), never into 'optimal':
    a strictly feasible LMI solves within the cap, and the same problem with a cap of 2 iterations is refused."""
    import cvxpy as cp

    from certgen.design.min_bound import SEARCH_MAX_ITER, SEARCH_OPTS, solve_optimal, solve_status

    assert SEARCH_OPTS["max_iter"] == SEARCH_MAX_ITER < 200  # below Clarabel's own default, or it caps nothing
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    P = cp.Variable((2, 2), symmetric=True)
    prob = cp.Problem(cp.Minimize(0), [P >> np.eye(2), A.T @ P + P @ A << -np.eye(2)])
    assert solve_optimal(prob, values=False)
    assert solve_status(prob, {**SEARCH_OPTS, "max_iter": 2}, values=False) == "failed"


def _clarabel_calls(monkeypatch) -> list[dict[str, object]]:  # type: ignore[no-untyped-def]
    """Record the options of every Clarabel call (at cvxpy's interface, below every certgen wrapper)."""
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    calls: list[dict[str, object]] = []
    orig = CLARABEL.solve_via_data

    def spy(self, data, warm_start, verbose, solver_opts, solver_cache=None):  # type: ignore[no-untyped-def]
        calls.append(dict(solver_opts))
        return orig(self, data, warm_start, verbose, solver_opts, solver_cache)

    monkeypatch.setattr(CLARABEL, "solve_via_data", spy)
    return calls


def test_every_clarabel_call_of_an_analysis_runs_one_thread(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """docs/derivations.md §8, "One solver thread": the sampled default (bound searches, the D1-D3 SDPs, the
    event rule's minimum dwell time and the fixed-rate rule's clock-dependent SDPs) passes max_threads = 1 to every
    solve, so a new solve path that forgets it fails here."""
    import certgen.design.min_bound as mb
    import certgen.design.min_bound_sampled as mbs
    import certgen.pipeline.rules as rules
    import certgen.pipeline.sampled as ps
    from certgen.pipeline import Options
    from certgen.pipeline.api import run_analysis
    from certgen.spec.load import load_spec
    from tests.helpers import SPECS

    # the in-process memos would serve this spec's designs from an earlier test in the same worker: fresh ones
    for mod, name in ((mb, "DESIGN_MEMO"), (mbs, "DESIGN_MEMO"), (mbs, "MAX_MEMO"), (mbs, "_PROBLEMS"),
                      (rules, "_MEMO"), (ps, "_COMM_MEMO"), (ps, "_PERIODIC_MEMO"), (ps, "_HSTAR_MEMO")):
        monkeypatch.setattr(mod, name, {})
    calls = _clarabel_calls(monkeypatch)
    res = run_analysis(load_spec(SPECS / "sampled_double_integrator.yaml"), Options(points=500, parallel=False))
    assert res.certificate.verdict == "certified"
    assert len(calls) > 50
    assert all(c.get("max_threads") == 1 for c in calls), [c for c in calls if c.get("max_threads") != 1][:3]


def test_the_threshold_search_re_solves_the_floored_search_s_problem_with_the_same_answer() -> None:
    """The largest-threshold search takes the problem the floored min-bound search compiled (one cvxpy compile
    fewer) and must find what it finds on a newly built problem: the same rate, chi, filter gains and V_p, bit for
    bit (each search starts with no Clarabel solver kept from the other's steps)."""
    import certgen.design.min_bound_sampled as mbs
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec
    from tests.helpers import SPECS

    model = build_model(load_spec(SPECS / "zhang_tanwani_2019_linear.yaml").spec)
    floors = ((1e-6, 1e-5), (1e-6, 1e-5))

    def designs(shared: bool) -> tuple[object, object, bool]:
        mbs._PROBLEMS.clear()
        low = mbs.search_sampled_min_bound(model, floors)
        first = list(mbs._PROBLEMS.values())
        if not shared:
            mbs._PROBLEMS.clear()
        target = 3 * math.log(low.chi) / min(low.rates)
        high = mbs.search_sampled_max_threshold(model, floors, target)
        return low, high, list(mbs._PROBLEMS.values()) == first and len(first) == 1

    low_s, high_s, reused = designs(shared=True)
    low_f, high_f, rebuilt_reused = designs(shared=False)
    assert reused and not rebuilt_reused  # one compiled problem served both searches (and only when shared)
    for a, b in ((low_s, low_f), (high_s, high_f)):
        assert a.chi == b.chi and a.rates == b.rates and a.gains == b.gains  # type: ignore[attr-defined]
        assert all(np.array_equal(x, y) for x, y in zip(a.M, b.M, strict=True))  # type: ignore[attr-defined]
    # the floors hold in the final numbers (theta_o >= 1e-6, theta_c >= 1e-5 per mode)
    assert all(t[0] >= 1e-6 and t[1] >= 1e-5 for t in map(mbs.threshold_ratios, high_s.gains))  # type: ignore[attr-defined]


def test_a_shared_problem_is_handed_out_with_no_solver_kept_and_per_thread() -> None:
    """_problem gives each search the compiled problem with cvxpy's solver cache emptied (where Clarabel allows an
    in-place update, a kept solver would make a step's numbers depend on the other search's steps) and never shares
    one problem between two threads (a search sets its Parameters before each step)."""
    import threading

    import certgen.design.min_bound_sampled as mbs
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec
    from tests.helpers import SPECS

    model = build_model(load_spec(SPECS / "zhang_tanwani_2019_linear.yaml").spec)
    mbs._PROBLEMS.clear()
    r_max = mbs._r_max(model)
    fz = mbs._problem(model, r_max, None, False)
    fz.prob._solver_cache["CLARABEL"] = "a solver left by an earlier search"
    again = mbs._problem(model, r_max, None, False)
    assert again is fz and "CLARABEL" not in fz.prob._solver_cache
    other: list[object] = []
    t = threading.Thread(target=lambda: other.append(mbs._problem(model, r_max, None, False)))
    t.start()
    t.join()
    assert other and other[0] is not fz
    mbs._PROBLEMS.clear()
