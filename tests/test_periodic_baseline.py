"""The periodic baseline in sampled certificates (issue #14 item 2): h* by monodromy and the certified periodic
samplers, re-checked here with an independent construction of the sampled loop (scipy's expm, written apart
from certgen.bounds.periodic_sampling)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from ruamel.yaml import YAML

from certgen.model.core import build_model
from certgen.pipeline import Options, run_analysis
from certgen.spec.load import load_data, load_spec
from tests.helpers import SPECS


def _loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flow F and sample map R on (x, z, y_d, z_d): x' = A x - B K z_d, z' = A z - B K z_d + L (y_d - C z)."""
    n, ny = A.shape[0], C.shape[0]
    F = np.zeros((3 * n + ny, 3 * n + ny))
    F[:n, :n], F[:n, n + ny + n:] = A, -B @ K
    F[n:2 * n, n:2 * n], F[n:2 * n, 2 * n:2 * n + ny], F[n:2 * n, 2 * n + ny:] = A - L @ C, L, -B @ K
    R = np.eye(3 * n + ny)
    R[2 * n:2 * n + ny, :] = 0.0
    R[2 * n:2 * n + ny, :n] = C  # y_d := C x
    R[2 * n + ny:, :] = 0.0
    R[2 * n + ny:, n:2 * n] = np.eye(n)  # z_d := z
    return F, R


def _rho(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.fixture(scope="module")
def linear() -> tuple[object, object]:
    loaded = load_spec(SPECS / "zhang_tanwani_2019_linear.yaml")
    analysis = run_analysis(loaded, Options(points=1000, compare=True))
    return analysis.model, analysis.certificate


def test_h_star_is_where_the_limiting_mode_loses_stability(linear: tuple[object, object]) -> None:
    model, cert = linear
    pb = cert.sampling.periodic  # type: ignore[attr-defined]
    assert pb is not None and pb.h_star is not None
    assert pb.h_star == pytest.approx(min(pb.h_star_modes.values()), rel=0, abs=0)
    for sm in model.sampled:  # type: ignore[attr-defined]
        F, R = _loop(sm.A, sm.B, sm.C, sm.K, sm.L)
        h = pb.h_star_modes[sm.name]
        # stable on a grid below h*_p (the claim is "for all h' in (0, h*]" at the scan points), unstable just above
        assert all(_rho(R @ sla.expm(F * t)) < 1 for t in np.linspace(0.02 * h, 0.995 * h, 60))
        assert _rho(R @ sla.expm(F * 1.005 * h)) > 1


def test_certified_periods_are_below_h_star_and_not_vacuous(linear: tuple[object, object]) -> None:
    _, cert = linear
    pb = cert.sampling.periodic  # type: ignore[attr-defined]
    assert pb.certified, pb.note
    hs = [c.h for c in pb.certified]
    assert hs == sorted(hs, reverse=True)
    assert all(h <= pb.h_star for h in hs) and max(hs) >= 0.1 * pb.h_star
    assert all(c.tau_a_bound > 0 and c.decay_rate > 0 and c.jump_gain >= 1 for c in pb.certified)


@pytest.mark.parametrize("factor", [1.05, 2.0])
def test_switching_slower_than_the_certified_bound_is_stable(linear: tuple[object, object], factor: float) -> None:
    """A two-mode periodic switching signal with dwell factor x the certified bound, both channels sampled every h
    and the clock restarted at each switch (the switch resamples both channels): the cycle's monodromy contracts."""
    model, cert = linear
    pb = cert.sampling.periodic  # type: ignore[attr-defined]
    for c in pb.certified:
        T = factor * c.tau_a_bound
        k, r = int(T // c.h), T - (T // c.h) * c.h
        M = np.eye(_loop(*(getattr(model.sampled[0], a) for a in "ABCKL"))[0].shape[0])  # type: ignore[attr-defined]
        for sm in model.sampled:  # type: ignore[attr-defined]
            F, R = _loop(sm.A, sm.B, sm.C, sm.K, sm.L)
            step = R @ sla.expm(F * c.h)
            M = sla.expm(F * r) @ np.linalg.matrix_power(step, k) @ R @ M
        assert _rho(M) < 1, (c.h, T)


def test_a_nonlinear_mode_gets_no_h_star_and_says_why() -> None:
    model = build_model(load_spec(SPECS / "zhang_tanwani_2019.yaml").spec)
    from certgen.pipeline.sampled import periodic_baseline

    pb = periodic_baseline(model)
    assert pb.h_star is None and pb.certified == [] and "expressions" in pb.note
    assert any(v is None for v in pb.h_star_modes.values()) and any(v is not None for v in pb.h_star_modes.values())
    # the nonlinear mode gets a labelled simulated estimate, of the order of the linear mode's exact h*
    est = pb.h_star_estimates["mode2"]
    assert est is not None and "evidence, not a certificate" in pb.note
    assert 0.5 * pb.h_star_modes["mode1"] < est < 1.5 * pb.h_star_modes["mode1"]  # type: ignore[operator]


@pytest.mark.parametrize("spec", ["zhang_tanwani_2019_linear.yaml", "sampled_double_integrator.yaml"])
def test_simulated_h_star_estimate_is_within_its_stated_accuracy_on_linear_modes(spec: str) -> None:
    """The simulated estimate (used for nonlinear modes) against the exact monodromy h* of linear modes: within
    the accuracy docs/periodic_sampling.md states (-10 % / +5 %), and the growth it rests on has the sign of
    ln rho(monodromy) well away from h* (at 0.8 h* and 1.2 h*)."""
    from certgen.bounds import periodic_sampling as ps
    from certgen.model.core import sampled_functions
    from certgen.simulate.fixed_rate import hstar_estimate, hstar_growth

    model = build_model(load_spec(SPECS / spec).spec)
    for sm in model.sampled:
        exact = float(ps.hstar(sm.A, sm.B, sm.C, sm.K, sm.L)[0])
        fn = sampled_functions(sm)
        est = hstar_estimate(fn, model.n_c)
        assert est is not None and 0.9 * exact <= est <= 1.05 * exact, (sm.name, est, exact)
        assert hstar_growth(fn, model.n_c, 0.8 * exact) < 0 < hstar_growth(fn, model.n_c, 1.2 * exact)


def test_tabuada_observer_loop_a_periodic_sampler_near_h_star_is_certified() -> None:
    """One mode (no switching, bound 0): the certificate's best periodic sampler runs at >= 0.5 h* (issue #15's
    stretch target for this spec), below h*, and h* is where the monodromy leaves the unit disc."""
    analysis = run_analysis(load_spec(SPECS / "tabuada_observer.yaml"), Options(points=500, compare=True))
    cert = analysis.certificate
    assert cert.verdict == "certified" and cert.tau_a_bound == 0.0
    pb = cert.sampling.periodic  # type: ignore[union-attr]
    assert pb is not None and pb.h_star is not None and pb.certified
    best = max(c.h for c in pb.certified)
    assert 0.5 * pb.h_star <= best <= pb.h_star
    sm = analysis.model.sampled[0]
    F, R = _loop(sm.A, sm.B, sm.C, sm.K, sm.L)
    assert _rho(R @ sla.expm(F * best)) < 1 < _rho(R @ sla.expm(F * 1.01 * pb.h_star))


def test_the_periodic_memo_tells_a_regional_spec_from_a_global_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same linear modes with and without a declared region: the global spec's certified samplers carry the
    lower end of their brackets, the regional one's none (the fixed-rate analysis is global only), whichever is
    analysed first in the process (the baseline is memoised on the modes)."""
    from certgen.pipeline import sampled as S

    monkeypatch.setattr(S, "PERIODIC_FRACTIONS", (0.9,))  # one sampler (with a bracket): the point is the key
    text = (SPECS / "sampled_double_integrator.yaml").read_text(encoding="utf-8")
    region = ("region:\n  box: {x1: [-1, 1], x2: [-1, 1], e1: [-0.5, 0.5], e2: [-0.5, 0.5], dy1: [-0.2, 0.2], "
              "dz1: [-0.2, 0.2], dz2: [-0.2, 0.2]}\nmodes:")
    assert text.count("\nmodes:") == 1
    models = {}
    for name, doc in (("global", text), ("regional", text.replace("\nmodes:", "\n" + region))):
        loaded = load_data(YAML(typ="safe").load(doc), name=name)
        models[name] = build_model(loaded.spec, loaded.family)
    assert models["regional"].region is not None and models["global"].region is None
    for order in (("global", "regional"), ("regional", "global")):
        monkeypatch.setattr(S, "_PERIODIC_MEMO", {})
        got = {name: S.periodic_baseline(models[name], True, 1.0) for name in order}
        assert got["global"].certified and got["regional"].certified, order
        assert any(p.lower for p in got["global"].certified), order
        assert not any(p.lower for p in got["regional"].certified), order


def test_a_mode_stable_up_to_the_scan_limit_is_reported_as_a_lower_bound() -> None:
    """hstar returns its scan limit when no period up to it destabilises the mode: that is h*_p >= limit, and the
    texts say so (a newcomer's soft tuning printed 'soft 20 s (monodromy)' for a mode stable beyond 25 s)."""
    from certgen.bounds.periodic_sampling import hstar
    from certgen.certificate import HSTAR_SCAN_LIMIT, PeriodicBaseline
    from certgen.report.rule import periodic_text

    # a stable plant with zero feedback: sampling never destabilises it
    h, details = hstar([[-1.0]], [[1.0]], [[1.0]], [[0.0]], [[0.5]])
    assert h == HSTAR_SCAN_LIMIT and details["crossing_found"] is False
    pb = PeriodicBaseline(h_star=0.4, h_star_modes={"soft": h, "stiff": 0.4}, method="m", certified=[], note="")
    value, how = pb.known()
    assert value == 0.4 and f"soft >= {HSTAR_SCAN_LIMIT:.4g} s" in how and "stiff 0.4 s (monodromy)" in how
    assert f"soft >= {HSTAR_SCAN_LIMIT:.4g} s" in periodic_text(pb)
