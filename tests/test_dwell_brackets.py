"""The dwell-time brackets in cascade certificates (issue #19): the certified MDT and the destabilising signals,
re-checked here by an independent matrix-exponential product built from the spec, in both directions."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from certgen.pipeline import Options, run_analysis
from certgen.spec.load import load_spec
from tests.helpers import SPECS


def _rho_of_signal(model: object, modes: list[str], dwells: list[float]) -> float:
    by = {m.name: m for m in model.modes}  # type: ignore[attr-defined]
    M = None
    for i, (name, T) in enumerate(zip(modes, dwells, strict=True)):
        m = by[name]
        A = np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]])
        step = sla.expm(A * T)
        nxt = modes[(i + 1) % len(modes)]
        jump = model.jumps.get((name, nxt))  # type: ignore[attr-defined]
        J = np.eye(A.shape[0]) if jump is None else jump.J
        step = J @ step
        M = step if M is None else step @ M
    assert M is not None
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.mark.parametrize("spec", ["cascade_two_mode.yaml"])
def test_the_bracket_holds_in_both_directions(spec: str) -> None:
    analysis = run_analysis(load_spec(SPECS / spec), Options(points=500, compare=True))
    cert, d = analysis.certificate, analysis.certificate.dwell
    assert d is not None and d.mdt is not None and d.mdt_lower is not None
    # every reported destabilising signal is destabilising (independent product, jumps included)
    for w in (d.mdt_lower, d.adt_lower):
        if w is not None:
            assert _rho_of_signal(analysis.model, w.modes, w.dwells) > 1
    # an MDT witness's bound is its shortest dwell
    assert min(d.mdt_lower.dwells) == pytest.approx(d.mdt_lower.bound, rel=1e-12)
    # certified values are never below a destabilising signal's (else the certificate would be false)
    assert d.mdt >= d.mdt_lower.bound
    if d.adt_lower is not None:
        assert cert.tau_a_bound is not None and cert.tau_a_bound >= d.adt_lower.bound
    # the MDT certificate is tight on this spec: within 5% of the unstable signal found
    assert d.mdt / d.mdt_lower.bound <= 1.05


def test_nonlinear_cascades_get_no_bracket() -> None:
    analysis = run_analysis(load_spec(SPECS / "cascade_nonlinear.yaml"), Options(points=500, compare=True))
    assert analysis.certificate.dwell is None


def _gc_margin_independent(model: object, P: list[np.ndarray], T: float) -> float:
    """Geromel & Colaneri at T, written here: P_i > 0, A_i'P_i + P_iA_i < 0, (J e^{A_i T})' P_j (J e^{A_i T}) < P_i."""
    modes = model.modes  # type: ignore[attr-defined]
    As = [np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]]) for m in modes]
    worst = np.inf
    for i, (mi, A) in enumerate(zip(modes, As, strict=True)):
        worst = min(worst, np.linalg.eigvalsh(P[i])[0], -np.linalg.eigvalsh(A.T @ P[i] + P[i] @ A)[-1])
        for j, mj in enumerate(modes):
            if i != j:
                jump = model.jumps.get((mi.name, mj.name))  # type: ignore[attr-defined]
                J = np.eye(A.shape[0]) if jump is None else jump.J
                M = J @ sla.expm(A * T)
                worst = min(worst, -np.linalg.eigvalsh(M.T @ P[j] @ M - P[i])[-1])
    return float(worst)


@pytest.mark.parametrize("spec", ["dwell_pair_1.yaml", "dwell_pair_3.yaml"])
def test_n0_one_gets_its_mdt_as_adt_certificate(spec: str) -> None:
    """Issue #19: with N0 = 1 an ADT signal has every dwell >= tau_a, so the certified MDT is the spec's ADT
    certificate; it is named with its N0, it is below the N0-uniform bound, its P passes G&C written here, and a
    hand-edited P fails certgen verify."""
    import json

    from certgen.certificate import Certificate
    from certgen.check.verify import verify_certificate

    loaded = load_spec(SPECS / spec)
    analysis = run_analysis(loaded, Options(points=500, compare=True))
    cert, d = analysis.certificate, analysis.certificate.dwell
    assert cert.N0 == 1 and d is not None and d.mdt is not None
    assert cert.tau_a_bound_n0 == d.mdt and cert.tau_a_bound is not None and d.mdt < cert.tau_a_bound
    assert f"with N0 = 1 (the spec's), every switching signal with average dwell time tau_a > {d.mdt:.4g}" in (
        cert.guarantee)
    if "lifted" not in d.mdt_method:
        assert _gc_margin_independent(analysis.model, [np.asarray(P) for P in d.mdt_lyapunov], d.mdt) > 0
    # the certified MDT is above the destabilising signal found (the bracket holds)
    assert d.mdt_lower is not None and d.mdt >= d.mdt_lower.bound
    ok = verify_certificate(cert, loaded, analysis.model)
    assert not ok.failed, [c.line() for c in ok.failed]
    data = json.loads(cert.to_json())
    P0 = np.asarray(data["dwell"]["mdt_lyapunov"][0])
    data["dwell"]["mdt_lyapunov"][0] = (P0 * 0.2).tolist()  # a P shrunk by hand: the jump inequality breaks
    bad = verify_certificate(Certificate.model_validate(data), loaded, analysis.model)
    assert any("Geromel" in c.name for c in bad.failed)
