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
