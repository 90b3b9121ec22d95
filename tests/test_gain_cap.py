"""The ISS gain cap on the cascade default (issue #15; docs/derivations.md §8, "The ISS gain cap").

Each claim is recomputed here from the spec's YAML (read with ruamel.yaml, not certgen's model) and the
certificate's matrices: the pair (a_p, gamma_p) holds as a matrix inequality, and gamma_p / lambda_min(M_p)
is at most 1e3 times the max-decay design's, which is recomputed from its own certificate the same way.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from certgen.pipeline import Options, analyze
from tests.helpers import ASSETS, SPECS, vp_matrix

CAP = 1e3
# the user loops where the bound-minimising default reached gains of 1e8 to 1e14 (the DC motor,
# linearised pendulum and mass-spring-damper), and shipped linear cascades
# (tests/assets/loops: not shipped specs, so that the suite over specs/ stays as fast as it was)
LOOPS = ASSETS / "loops"
SPEC_PATHS = [LOOPS / "dc_motor_cascade.yaml", LOOPS / "pendulum_cascade.yaml",
              LOOPS / "mass_spring_damper_cascade.yaml", SPECS / "cascade_two_mode.yaml", SPECS / "dwell_pair_1.yaml"]


def _worst_decrease_eig(raw: dict, i: int, M: np.ndarray, a: float, gamma: float) -> float:
    """Largest eigenvalue of [[Acal'M + M Acal + a M, M Ecal], [Ecal'M, -gamma I]], relative to |M|."""
    m = raw["modes"][i]
    if "B" not in m:
        # a plain switched linear mode (A alone): the documented stage e' = -f e + d, B = 0,
        # f = 2 max(1, max_p |A_p|_2) (docs/derivations.md §10), written out here from the spec's own matrices
        f = 2.0 * max([1.0] + [float(np.linalg.norm(np.array(q["A"], dtype=float), 2)) for q in raw["modes"]])
        n = len(m["A"])
        m = {"A": m["A"], "B": [[0.0]] * n, "F": [[-f]], "G": [[1.0]]}
    A, B, F, G = (np.array(m[k], dtype=float) for k in "ABFG")
    nc, no = A.shape[0], F.shape[0]
    Acal = np.block([[A, B], [np.zeros((no, nc)), F]])
    return _decrease_eig(Acal, np.vstack([np.zeros((nc, G.shape[1])), G]), M, a, gamma)


def _decrease_eig(Acal: np.ndarray, Ecal: np.ndarray, M: np.ndarray, a: float, gamma: float) -> float:
    """Largest eigenvalue of the decrease form of z' = Acal z + Ecal d at (a, gamma), relative to |M|."""
    top = Acal.T @ M + M @ Acal + a * M
    big = np.block([[top, M @ Ecal], [Ecal.T @ M, -gamma * np.eye(Ecal.shape[1])]])
    scale = max(float(np.linalg.norm(M, 2)), gamma)
    return float(np.linalg.eigvalsh(0.5 * (big + big.T)).max()) / scale


def _normalised(cert: object, raw: dict) -> list[float]:
    out = []
    for i, mode in enumerate(cert.modes):  # type: ignore[attr-defined]
        M = vp_matrix(cert, i)
        # the claimed pair holds (tolerance 1e-9 relative to |M| and gamma: floating point, stated)
        assert _worst_decrease_eig(raw, i, M, mode.a_p, mode.gamma_p) <= 1e-9, mode.name
        out.append(mode.gamma_p / float(np.linalg.eigvalsh(M).min()))
    return out


@pytest.mark.parametrize("path", SPEC_PATHS, ids=lambda p: p.stem)
def test_default_gain_is_within_the_cap_of_max_decay(path: Path) -> None:
    name = path.name
    raw = YAML(typ="safe").load(path.read_text())
    cert = analyze(path, Options(points=500, compare=False))
    ref = analyze(path, Options(points=500, compare=False, objective="max-decay"))
    assert cert.verdict == "certified" and cert.objective == "min-bound", cert.theorem
    got, want = _normalised(cert, raw), _normalised(ref, raw)
    for g, r, mode in zip(got, want, cert.modes, strict=True):
        assert g <= CAP * r, f"{name} {mode.name}: normalised gain {g:.3g} > {CAP:g} x max-decay's {r:.3g}"
    # the record in the certificate is the same number
    assert cert.gain_cap is not None
    for g, mode in zip(got, cert.modes, strict=True):
        assert cert.gain_cap.gain[mode.name] == pytest.approx(g, rel=1e-9)


def test_the_price_is_listed_and_small_on_cascade_two_mode() -> None:
    cert = analyze(SPECS / "cascade_two_mode.yaml", Options(points=500, compare=True))
    gc = cert.gain_cap
    assert gc is not None and gc.uncapped_tau_a_bound is not None and gc.uncapped_ratio is not None
    assert cert.tau_a_bound is not None
    # the uncapped search's gain is what the cap removes (docs: 2e4 x max-decay's), its bound is listed
    assert gc.uncapped_ratio > CAP
    assert any(b.tau_a_bound == gc.uncapped_tau_a_bound and "uncapped" in b.construction for b in cert.bounds)
    # and the cap costs under 1 % of the bound here (README: 2.1473 -> 2.1491)
    assert cert.tau_a_bound <= 1.01 * gc.uncapped_tau_a_bound


# --- sampled loops: V_p's ISS pair along the unsampled cascade (informational; Theorem 2 does not use it) -------

# the shipped linear sampled specs and sampled versions of the user loops (tests/assets/loops)
SAMPLED_LINEAR = [SPECS / "sampled_double_integrator.yaml", SPECS / "zhang_tanwani_2019_linear.yaml",
                  LOOPS / "dc_motor_sampled.yaml", LOOPS / "pendulum_sampled.yaml",
                  LOOPS / "mass_spring_damper_sampled.yaml"]


def _sampled_cascade(m: dict) -> tuple[np.ndarray, np.ndarray]:
    """(Acal, Ecal) of the unsampled cascade of a linear sampled mode, from its YAML: x' = (A - BK) x - BK e,
    e' = (A - LC) e + L d (the observer error e = z - x; d the output's sampling error)."""
    A, B, C = (np.array(m["plant"][k], dtype=float) for k in "ABC")
    L, K = np.array(m["observer"]["L"], dtype=float), np.array(m["controller"]["K"], dtype=float)
    n = A.shape[0]
    Acal = np.block([[A - B @ K, -B @ K], [np.zeros((n, n)), A - L @ C]])
    return Acal, np.vstack([np.zeros((n, L.shape[1])), L])


def _sampled_normalised(cert: object, raw: dict) -> list[float]:
    out = []
    for i, mode in enumerate(cert.modes):  # type: ignore[attr-defined]
        M = vp_matrix(cert, i)
        Acal, Ecal = _sampled_cascade(raw["modes"][i])
        # the claimed pair holds (relative 1e-9, floating point)
        assert _decrease_eig(Acal, Ecal, M, mode.a_p, mode.gamma_p) <= 1e-9, mode.name
        out.append(mode.gamma_p / float(np.linalg.eigvalsh(M).min()))
    return out


@pytest.mark.parametrize("path", SAMPLED_LINEAR, ids=lambda p: p.stem)
def test_sampled_default_gain_is_within_the_cap_of_max_decay(path: Path) -> None:
    """Before (a_p at the exact rate backed off by 1e-6): 9467 x max-decay's on sampled_double_integrator."""
    raw = YAML(typ="safe").load(path.read_text())
    cert = analyze(path, Options(points=500, compare=False))
    ref = analyze(path, Options(points=500, compare=False, objective="max-decay"))
    assert cert.verdict == "certified" and cert.objective == "min-bound", cert.theorem
    for i, (g, r) in enumerate(zip(_sampled_normalised(cert, raw), _sampled_normalised(ref, raw), strict=True)):
        assert g <= CAP * r, f"{path.stem} {cert.modes[i].name}: normalised gain {g:.3g} > {CAP:g} x {r:.3g}"
        # the pair is V_p's exact rate backed off by 1 %: a_p / exact rate = 0.99 to float rounding
        M = vp_matrix(cert, i)
        Acal, _ = _sampled_cascade(raw["modes"][i])
        S = -(Acal.T @ M + M @ Acal)
        exact = float(np.min(np.linalg.eigvals(np.linalg.solve(M, 0.5 * (S + S.T))).real))
        assert cert.modes[i].a_p == pytest.approx(0.99 * exact, rel=1e-6)
