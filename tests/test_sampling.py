"""Sampled-output-feedback kind (Theorem 2, D1-D3): every number the certificate relies on, recomputed here.

Independent of certgen's own arithmetic: spec matrices are read with ruamel directly, the closed loop
and the filters are re-implemented in plain numpy, the ISS gains are re-derived from the certificate's
P matrices, and chi is the top generalised eigenvalue (scipy) of (M_q, M_p), M_p = blkdiag(P_c, w P_o).
Notation (sampling.py docstring, DESIGN.md): e = z - x, d_y = y_d - y, d_z = z_d - z,
S = V_p + eta_o + eta_c with V_p = w e'P_o e + x'P_c x, and the decrease coefficients

    k_o  = w a_o - gamma_c - rho_c / (2 lambda_min(P_o))
    k_c  = a_c - rho_o ||C||^2 / lambda_min(P_c) - rho_c / (2 lambda_min(P_c))
    k_eo = beta_o - (w gamma_o + gamma_o^f) mu_o^2,   k_ec = beta_c - (gamma_c_d + gamma_c^f) mu_c^2

whose minimum min(k_o / w, k_c, k_eo, k_ec) over modes is the rate lambda c0 of Theorem 2.

Tolerances: gains and bounds are compared at a relative 1e-7 (certgen's SAFETY factor is 1e-9);
pointwise decrease claims at a relative 1e-9 of the sum of the absolute values of their terms.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.certificate import Certificate
from certgen.cli.app import app
from certgen.pipeline import Options, analyze
from tests.helpers import ASSETS, SPECS

BAD = ASSETS / "sampled"
#: this file recomputes the D1-D3 design (Theorem 2 as derived), so it pins that objective; the default,
#: the threshold-floored LMI design, is tested in test_tightness_sampled.py (and in section 6 below)
OPTS = Options(points=2000, objective="max-decay", compare=False)  # comparisons: test_tightness_sampled.py
#: relative tolerance on recomputed gains and bounds
RTOL = 1e-7
#: relative tolerance on pointwise inequalities (scaled by the absolute size of their terms)
PTOL = 1e-9


# --- independent helpers ----------------------------------------------------------------------------


def _lmin(M: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())


def _lmax(M: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())


def _n2(M: np.ndarray) -> float:
    return float(np.linalg.norm(M, 2))


@dataclass(frozen=True)
class Mats:
    """One sampled mode as in the spec: x' = A x + B u_d, y = C x, z' = A z + B u_d + L (y_d - C z)."""

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    K: np.ndarray

    @property
    def F(self) -> np.ndarray:
        return self.A - self.L @ self.C

    @property
    def Acl(self) -> np.ndarray:
        return self.A - self.B @ self.K


def _load(path: Path) -> dict[str, Any]:
    data = YAML(typ="safe").load(path.read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def read_modes(path: Path) -> tuple[float, list[Mats]]:
    """lambda and the mode matrices, read with ruamel (not through certgen's loader); linear modes only."""
    data = _load(path)
    lam = float(data.get("design", {}).get("lambda", 0.5))
    out = []
    for m in data["modes"]:
        arr = {k: np.array(v, dtype=float) for k, v in (*m["plant"].items(), *m["observer"].items(),
                                                      *m["controller"].items())}
        out.append(Mats(m["name"], arr["A"], arr["B"], arr["C"], arr["L"], arr["K"]))
    return lam, out


def _is_linear_sampled(path: Path) -> bool:
    data = _load(path)
    return data.get("kind") == "sampled-output-feedback" and all("A" in m["plant"] for m in data["modes"])


#: every shipped sampled spec, and those whose modes are all given by matrices (recomputable here)
# the tests below are about switching loops; a one-mode spec (tabuada_observer) has no ADT bound to compare and
# is covered by tests/test_periodic_baseline.py
# a family (ranged parameters) is certified over its box and recomputed at its vertices in test_sampled_family.py
SAMPLED_SPECS = [p for p in sorted(SPECS.glob("*.yaml")) if _load(p).get("kind") == "sampled-output-feedback"
                 and len(_load(p)["modes"]) > 1
                 and not any("range" in e for e in (_load(p).get("parameters") or {}).values())]
LINEAR_SPECS = [p for p in SAMPLED_SPECS if _is_linear_sampled(p)]


@dataclass(frozen=True)
class Gains:
    """The Section 3 constants re-derived from P_o, P_c (Q from the spec matrices, not the certificate)."""

    a_o: float
    gamma_o: float
    a_c: float
    gamma_c: float
    gamma_c_d: float
    nu_bar: float
    a_p: float


def recompute_gains(m: Mats, Po: np.ndarray, Pc: np.ndarray, w: float) -> Gains:
    """a_o = qo/(2 lmax Po), gamma_o = 2||Po L||^2/qo; the three-term Young split of
    2 x'Pc(-BK)(e + d_z) gives gamma_c = 4||Pc BK||^2/(qc lmin Po) on V_o and gamma_c_d = 4||Pc BK||^2/qc."""
    Qo = -(m.F.T @ Po + Po @ m.F)
    Qc = -(m.Acl.T @ Pc + Pc @ m.Acl)
    qo, qc = _lmin(Qo), _lmin(Qc)
    a_o, a_c = qo / (2 * _lmax(Po)), qc / (2 * _lmax(Pc))
    gamma_o = 2 * _n2(Po @ m.L) ** 2 / qo
    pbk = _n2(Pc @ m.B @ m.K) ** 2
    gamma_c, gamma_c_d = 4 * pbk / (qc * _lmin(Po)), 4 * pbk / qc
    nu_bar = gamma_c / a_o
    return Gains(a_o, gamma_o, a_c, gamma_c, gamma_c_d, nu_bar, min(a_c, a_o * (1 - nu_bar / w)))


FILT_KEYS = ("beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c")


@dataclass(frozen=True)
class Filt:
    """The emitted filter and event coefficients of one mode (the filter gammas are gamma^f)."""

    beta_o: float
    rho_o: float
    gamma_o: float
    mu_o: float
    beta_c: float
    rho_c: float
    gamma_c: float
    mu_c: float


def conditions(m: Mats, Po: np.ndarray, Pc: np.ndarray, w: float, g: Gains, f: Filt,
               lam: float) -> dict[str, tuple[float, float]]:
    """D2-D3 (quadratic, errata fixed) as {label: (lhs, rhs)}, each meaning lhs <= rhs."""
    c2 = _n2(m.C) ** 2
    return {
        "D2 (output)": ((w * g.gamma_o + f.gamma_o) * f.mu_o**2, (1 - lam) * f.beta_o),
        "D2 (input)": ((g.gamma_c_d + f.gamma_c) * f.mu_c**2, (1 - lam) * f.beta_c),
        "D3 (output)": (f.rho_o * c2 / _lmin(Pc), (1 - lam) * g.a_c / 2),
        "D3 (input, x part)": (f.rho_c / (2 * _lmin(Pc)), (1 - lam) * g.a_c / 2),
        "D3 (input, e part)": (f.rho_c / (2 * _lmin(Po)), (1 - lam) * g.gamma_c),
    }


def decrease_coefficients(m: Mats, Po: np.ndarray, Pc: np.ndarray, w: float, g: Gains,
                          f: Filt) -> dict[str, float]:
    c2 = _n2(m.C) ** 2
    return {
        "k_o/w": (w * g.a_o - g.gamma_c - f.rho_c / (2 * _lmin(Po))) / w,
        "k_c": g.a_c - f.rho_o * c2 / _lmin(Pc) - f.rho_c / (2 * _lmin(Pc)),
        "k_eo": f.beta_o - (w * g.gamma_o + f.gamma_o) * f.mu_o**2,
        "k_ec": f.beta_c - (g.gamma_c_d + f.gamma_c) * f.mu_c**2,
    }


def chi_pairs(Ms: list[np.ndarray]) -> float:
    """sup V_q / V_p over ordered pairs p != q: top generalised eigenvalue of (M_q, M_p); 1 for one mode."""
    vals = [float(sla.eigh(Ms[j], Ms[i], eigvals_only=True).max())
            for i in range(len(Ms)) for j in range(len(Ms)) if i != j]
    return max(vals) if vals else 1.0


def flow_derivative(m: Mats, Po: np.ndarray, Pc: np.ndarray, w: float, f: Filt, x: np.ndarray, e: np.ndarray,
                    dy: np.ndarray, dz: np.ndarray, eta_o: np.ndarray,
                    eta_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S and dS/dt along the real closed loop (rows are points), and the absolute size of the terms.

    x' = A x - B K z_d, z' = A z - B K z_d + L (y_d - C z), with z = x + e, z_d = z + d_z, y_d = C x + d_y.
    """
    z = x + e
    y = x @ m.C.T
    y_d, z_d = y + dy, z + dz
    u_d = -z_d @ m.K.T
    xdot = x @ m.A.T + u_d @ m.B.T
    zdot = z @ m.A.T + u_d @ m.B.T + (y_d - z @ m.C.T) @ m.L.T
    ev = z - x
    edot = zdot - xdot
    vp = w * np.einsum("ij,jk,ik->i", ev, Po, ev) + np.einsum("ij,jk,ik->i", x, Pc, x)
    t_o = 2 * w * np.einsum("ij,jk,ik->i", ev, Po, edot)
    t_c = 2 * np.einsum("ij,jk,ik->i", x, Pc, xdot)
    fo = [-f.beta_o * eta_o, f.rho_o * np.sum(y**2, 1), f.gamma_o * np.sum((y - y_d) ** 2, 1)]
    fc = [-f.beta_c * eta_c, f.rho_c * np.sum(z**2, 1) / 4, f.gamma_c * np.sum((z - z_d) ** 2, 1)]
    sdot = t_o + t_c + sum(fo) + sum(fc)
    size = np.abs(t_o) + np.abs(t_c) + sum(np.abs(t) for t in fo + fc) + np.abs(vp) + eta_o + eta_c
    return vp + eta_o + eta_c, sdot, size


def flow_sample(m: Mats, f: Filt, count: int, seed: int) -> tuple[np.ndarray, ...]:
    """Flow-set points: (x, e) over six decades, eta over six more, d's on (60 %) or inside the balls."""
    rng = np.random.default_rng(seed)
    n, ny = m.A.shape[0], m.C.shape[0]
    xe = rng.standard_normal((count, 2 * n)) * 10 ** rng.uniform(-3, 3, (count, 1))
    r = np.linalg.norm(xe, axis=1)
    eta_o = (r * 10 ** rng.uniform(-3, 3, count)) ** 2
    eta_c = (r * 10 ** rng.uniform(-3, 3, count)) ** 2

    def ball(dim: int, radius: np.ndarray) -> np.ndarray:
        u = rng.standard_normal((count, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        t = np.where(rng.uniform(size=count) < 0.6, 1.0, rng.uniform(size=count) ** (1 / dim))
        return u * (t * radius)[:, None]

    dy = ball(ny, f.mu_o * np.sqrt(eta_o))
    dz = ball(n, f.mu_c * np.sqrt(eta_c))
    return xe[:, :n], xe[:, n:], dy, dz, eta_o, eta_c


def worst_case_form(m: Mats, Po: np.ndarray, Pc: np.ndarray, w: float, f: Filt, rate: float) -> np.ndarray:
    """The margin -rate S - S' with eta at its flow-set minimum (eta = |d|^2 / mu^2) is a quadratic form in
    v = (x, e, d_y, d_z); its matrix by polarisation of the numpy closed loop above (not certgen's matrix)."""
    n, ny = m.A.shape[0], m.C.shape[0]
    dim = 3 * n + ny

    def margin(v: np.ndarray) -> np.ndarray:
        x, e, dy, dz = v[:, :n], v[:, n : 2 * n], v[:, 2 * n : 2 * n + ny], v[:, 2 * n + ny :]
        eo, ec = np.sum(dy**2, 1) / f.mu_o**2, np.sum(dz**2, 1) / f.mu_c**2
        s, sdot, _ = flow_derivative(m, Po, Pc, w, f, x, e, dy, dz, eo, ec)
        return -rate * s - sdot

    eye = np.eye(dim)
    plus = margin(np.array([eye[i] + eye[j] for i in range(dim) for j in range(dim)])).reshape(dim, dim)
    minus = margin(np.array([eye[i] - eye[j] for i in range(dim) for j in range(dim)])).reshape(dim, dim)
    N = (plus - minus) / 4
    return 0.5 * (N + N.T)


def cert_json(cert: Certificate) -> dict[str, Any]:
    """The certificate as its JSON contract (what a user reads), not the Python object."""
    return json.loads(cert.to_json())


def cert_mode(d: dict[str, Any], i: int) -> tuple[np.ndarray, np.ndarray, float, Filt]:
    mc, sm = d["modes"][i], d["sampling"]["modes"][i]
    f = Filt(*(float(sm[k]) for k in FILT_KEYS))
    return np.array(mc["P_o"]), np.array(mc["P_c"]), float(mc["weight"]), f


_CACHE: dict[str, Certificate] = {}


def shipped(path: Path) -> Certificate:
    """One analysis per shipped spec per test session (each takes about a second)."""
    key = str(path)
    if key not in _CACHE:
        _CACHE[key] = analyze(path, OPTS)
    return _CACHE[key]


def mode_yaml(m: Mats, given: dict[str, Any] | None = None) -> str:
    """One mode as YAML flow mappings (JSON is YAML 1.2; json writes floats with repr, which round-trips)."""
    js = json.dumps
    text = (f"  - name: {m.name}\n"
            f"    plant: {{A: {js(m.A.tolist())}, B: {js(m.B.tolist())}, C: {js(m.C.tolist())}}}\n"
            f"    observer: {{L: {js(m.L.tolist())}}}\n"
            f"    controller: {{K: {js(m.K.tolist())}}}\n")
    if given:
        text += f"    given: {js(given)}\n"
    return text


def spec_yaml(name: str, lam: float, modes: list[str]) -> str:
    return (f"certgen: 1\nname: {name}\nkind: sampled-output-feedback\ndesign: {{lambda: {lam!r}}}\n"
            "modes:\n" + "".join(modes))


# --- 1. design inequalities, gains and the Theorem 2 bound ----------------------------------------------


def test_shipped_sampled_specs_found():
    names = {p.name for p in SAMPLED_SPECS}
    assert {"zhang_tanwani_2019_linear.yaml", "sampled_double_integrator.yaml"} <= names


@pytest.mark.parametrize("spec", LINEAR_SPECS, ids=lambda p: p.stem)
def test_gains_and_design_inequalities_recomputed(spec):
    cert = shipped(spec)
    assert cert.verdict == "certified", cert.reasons
    d = cert_json(cert)
    lam, mats = read_modes(spec)
    assert d["sampling"]["lambda"] == lam
    for i, m in enumerate(mats):
        Po, Pc, w, f = cert_mode(d, i)
        mc = d["modes"][i]
        assert mc["name"] == m.name == d["sampling"]["modes"][i]["name"]
        g = recompute_gains(m, Po, Pc, w)
        for key in ("a_o", "gamma_o", "a_c", "gamma_c", "gamma_c_d", "nu_bar", "a_p"):
            assert mc[key] == pytest.approx(getattr(g, key), rel=RTOL), (m.name, key)
        # the filters of the module docstring: beta = a, filter gammas = the ISS gains of d_y and d_z
        assert f.beta_o == pytest.approx(g.a_o, rel=RTOL) and f.beta_c == pytest.approx(g.a_c, rel=RTOL)
        assert f.gamma_o == pytest.approx(g.gamma_o, rel=RTOL)
        assert f.gamma_c == pytest.approx(g.gamma_c_d, rel=RTOL)
        assert min(f.beta_o, f.beta_c, f.rho_o, f.rho_c, f.mu_o, f.mu_c) > 0  # D1, D3 positivity
        conds = conditions(m, Po, Pc, w, g, f, lam)
        for label, (lhs, rhs) in conds.items():
            assert lhs <= rhs * (1 + 1e-12), f"{m.name}: {label}: lhs = {lhs!r} > rhs = {rhs!r}"
        # not merely satisfied but designed at the boundary (up to certgen's relative SAFETY = 1e-9):
        # a threshold far below its bound would be a needlessly conservative design
        for label in ("D2 (output)", "D2 (input)", "D3 (output)"):
            lhs, rhs = conds[label]
            assert lhs >= rhs * (1 - 1e-6), f"{m.name}: {label} not tight: {lhs!r} vs {rhs!r}"
        tight = max(conds[k][0] / conds[k][1] for k in ("D3 (input, x part)", "D3 (input, e part)"))
        assert tight >= 1 - 1e-6, f"{m.name}: rho_c binds neither D3 (input) condition"


@pytest.mark.parametrize("spec", LINEAR_SPECS, ids=lambda p: p.stem)
def test_theorem2_bound_recomputed(spec):
    d = cert_json(shipped(spec))
    lam, mats = read_modes(spec)
    rates, Ms = [], []
    for i, m in enumerate(mats):
        Po, Pc, w, f = cert_mode(d, i)
        k = decrease_coefficients(m, Po, Pc, w, recompute_gains(m, Po, Pc, w), f)
        assert min(k.values()) > 0, (m.name, k)
        rates.append(min(k.values()))
        Ms.append(sla.block_diag(Pc, w * Po))
        # per-mode c0_p is the mode's own rate / lambda
        assert d["sampling"]["modes"][i]["c0_p"] == pytest.approx(min(k.values()) / lam, rel=RTOL)
    s = d["sampling"]
    r = lam * s["c0"]
    assert r <= min(rates) and r == pytest.approx(min(rates), rel=RTOL)
    chi = chi_pairs(Ms)
    assert s["chi"] >= chi and s["chi"] == pytest.approx(chi, rel=RTOL)
    assert d["chi_bar"] == s["chi"]
    assert s["zeta_star"] == pytest.approx(math.log(max(chi, 1.0)) / s["c0"], rel=RTOL)
    assert d["tau_a_bound"] == pytest.approx(math.log(max(s["chi"], 1.0)) / r, rel=1e-12)
    assert d["tau_a_bound"] == pytest.approx(math.log(max(chi, 1.0)) / min(rates), rel=RTOL)
    assert d["tau_a_bound"] == pytest.approx(s["zeta_star"] / lam, rel=1e-12)  # lambda tau_a > zeta*


# --- 5. Corollary 1 for the same loop without sampling ---------------------------------------------


@pytest.mark.parametrize("spec", SAMPLED_SPECS, ids=lambda p: p.stem)
def test_corollary1_bound_below_theorem2(spec):
    """a_p from the P's and the spec matrices for linear modes; for expression modes (whose gains come from
    a sector/LDI analysis not redone here) from a_p = min(a_c, a_o (1 - nu_bar / w)) on their constants."""
    d = cert_json(shipped(spec))
    assert d["verdict"] == "certified", d["reasons"]
    raw = _load(spec)["modes"]
    a_ps, Ms = [], []
    for i, mc in enumerate(d["modes"]):
        Po, Pc, w, _ = cert_mode(d, i)
        if "A" in raw[i]["plant"]:
            p = raw[i]
            m = Mats(mc["name"], *(np.array(p[blk][k], dtype=float) for blk, k in
                                   (("plant", "A"), ("plant", "B"), ("plant", "C"), ("observer", "L"),
                                    ("controller", "K"))))
            a_ps.append(recompute_gains(m, Po, Pc, w).a_p)
        else:
            a_ps.append(min(mc["a_c"], mc["a_o"] * (1 - mc["nu_bar"] / w)))
        Ms.append(sla.block_diag(Pc, w * Po))
    chi = chi_pairs(Ms)
    assert chi > 1  # the shipped specs switch between different V_p's
    cor1 = d["sampling"]["corollary1_tau_a_bound"]
    assert cor1 == pytest.approx(math.log(max(chi, 1.0)) / min(a_ps), rel=1e-6)
    assert cor1 < d["tau_a_bound"]


# --- 2. the flow-set decrease on the real closed loop ----------------------------------------------


@pytest.mark.parametrize("spec", LINEAR_SPECS, ids=lambda p: p.stem)
def test_flow_set_decrease_on_sampled_points(spec):
    d = cert_json(shipped(spec))
    lam, mats = read_modes(spec)
    rate = lam * d["sampling"]["c0"]
    for i, m in enumerate(mats):
        Po, Pc, w, f = cert_mode(d, i)
        x, e, dy, dz, eo, ec = flow_sample(m, f, 4000, seed=100 + i)
        s, sdot, size = flow_derivative(m, Po, Pc, w, f, x, e, dy, dz, eo, ec)
        excess = (sdot + rate * s) / size
        worst = int(np.argmax(excess))
        assert excess[worst] <= PTOL, (
            f"{m.name}: S' = {sdot[worst]!r} > -lambda c0 S = {-rate * s[worst]!r} at x = {x[worst]}, "
            f"e = {e[worst]}, d_y = {dy[worst]}, d_z = {dz[worst]}, eta = ({eo[worst]!r}, {ec[worst]!r})")


@pytest.mark.parametrize("spec", LINEAR_SPECS, ids=lambda p: p.stem)
def test_flow_set_decrease_worst_case(spec):
    """Exact over the whole flow set: with beta >= lambda c0 the margin grows with eta, so the worst eta is
    its flow-set minimum |d|^2 / mu^2 and the claim is that a quadratic form is positive semidefinite."""
    d = cert_json(shipped(spec))
    lam, mats = read_modes(spec)
    rate = lam * d["sampling"]["c0"]
    for i, m in enumerate(mats):
        Po, Pc, w, f = cert_mode(d, i)
        assert f.beta_o >= rate and f.beta_c >= rate
        N = worst_case_form(m, Po, Pc, w, f, rate)
        evals, evecs = np.linalg.eigh(N)
        assert evals[0] >= -PTOL * _n2(N), f"{m.name}: worst-case form has eigenvalue {evals[0]!r}"
        # the minimising direction, as a point on the event boundary, evaluated directly
        n, ny = m.A.shape[0], m.C.shape[0]
        v = evecs[:, :1].T
        dyv, dzv = v[:, 2 * n : 2 * n + ny], v[:, 2 * n + ny :]
        s, sdot, size = flow_derivative(m, Po, Pc, w, f, v[:, :n], v[:, n : 2 * n], dyv, dzv,
                                        np.sum(dyv**2, 1) / f.mu_o**2, np.sum(dzv**2, 1) / f.mu_c**2)
        assert float((sdot + rate * s)[0]) <= PTOL * float(size[0])


# --- 2b. a threshold 3x beyond the design is caught, with a real witness -----------------------------


DI = SPECS / "sampled_double_integrator.yaml"


@pytest.mark.parametrize(("key", "mode_index"), [("mu_o", 0), ("mu_c", 1)])
def test_enlarged_threshold_fails_with_real_witness(write_spec, key, mode_index):
    base = cert_json(shipped(DI))
    lam, mats = read_modes(DI)
    designed = base["sampling"]["modes"][mode_index][key]
    given = {key: 3 * designed}
    modes = [mode_yaml(m, given if i == mode_index else None) for i, m in enumerate(mats)]
    path = write_spec(spec_yaml(f"enlarged-{key.replace('_', '-')}", lam, modes))
    cert = analyze(path, OPTS)
    d = cert_json(cert)
    target = mats[mode_index]
    # the same P's are designed again (deterministic), so the threshold is 3x the design, nothing else moved
    Po, Pc, w, f = cert_mode(d, mode_index)
    assert np.allclose(Po, base["modes"][mode_index]["P_o"], rtol=1e-9, atol=0)
    assert getattr(f, key) == 3 * designed
    assert d["verdict"] == "not-certified"
    assert any(f"mode '{target.name}'" in r for r in d["reasons"]), d["reasons"]
    # D2 fails by exactly the factor 9 on mu^2, recomputed
    g = recompute_gains(target, Po, Pc, w)
    label = "D2 (output)" if key == "mu_o" else "D2 (input)"
    lhs, rhs = conditions(target, Po, Pc, w, g, f, lam)[label]
    assert lhs > rhs
    d2 = [c for c in d["checks"] if c["name"].startswith(label) and c["mode"] == target.name]
    assert len(d2) == 1 and d2[0]["status"] == "failed"
    assert d2[0]["worst_margin"] == pytest.approx(rhs - lhs, rel=1e-6)
    # the grid check on the real closed loop fails in this mode with a witness
    grid = [c for c in d["checks"] if c["method"] == "grid" and c["status"] == "failed"]
    assert [c["mode"] for c in grid] == [target.name], grid
    wit = grid[0]["witness"]
    n, ny = target.A.shape[0], target.C.shape[0]
    names = ([f"x{j + 1}" for j in range(n)] + [f"e{j + 1}" for j in range(n)]
             + [f"dy{j + 1}" for j in range(ny)] + [f"dz{j + 1}" for j in range(n)]
             + ["sqrt_eta_o", "sqrt_eta_c"])
    assert set(wit) == set(names)  # the JSON sorts keys; the names are the contract
    pt = np.array([[wit[k] for k in names]])
    x, e = pt[:, :n], pt[:, n : 2 * n]
    dy, dz = pt[:, 2 * n : 2 * n + ny], pt[:, 2 * n + ny : 3 * n + ny]
    so, sc = pt[0, -2], pt[0, -1]
    # the witness lies in the flow set of the (enlarged) rule
    assert so >= 0 and sc >= 0
    assert np.linalg.norm(dy) <= f.mu_o * so * (1 + 1e-9) and np.linalg.norm(dz) <= f.mu_c * sc * (1 + 1e-9)
    rate = max(lam * d["sampling"]["c0"], 0.0)
    s, sdot, size = flow_derivative(target, Po, Pc, w, f, x, e, dy, dz, np.array([so**2]), np.array([sc**2]))
    excess = float((sdot + rate * s)[0])
    # a real violation, far above rounding: S grows (so no decrease rate >= 0 holds there)
    assert excess > 1e-6 * float(size[0]), (excess, float(size[0]))
    assert sdot[0] > 0
    # and it is the margin certgen reported (normalised by |witness|^2)
    assert -excess / float(np.sum(pt**2)) == pytest.approx(grid[0]["worst_margin"], rel=1e-6)


# --- 3. bad specs (exit 2 with the YAML path) and non-Hurwitz modes (exit 1) --------------------------


def _run(path: Path) -> Any:
    return CliRunner().invoke(app, ["analyze", str(path), "--points", "1000", "--format", "json"])


@pytest.mark.parametrize(
    ("spec", "path", "detail"),
    [
        ("bad_L_rows.yaml", "modes[0].observer.L", r"shape \(3, 1\); expected \(2, 1\)"),
        ("bad_K_cols.yaml", "modes[1].controller.K", r"shape \(1, 3\); expected \(1, 2\)"),
        ("bad_C_cols.yaml", "modes[1].plant.C", r"shape \(1, 3\); expected \(1, 2\)"),
    ],
)
def test_bad_shapes_exit_2_with_yaml_path(spec, path, detail):
    res = _run(BAD / spec)
    assert res.exit_code == 2, res.output
    assert spec in res.output and path in res.output, res.output
    assert re.search(detail, res.output), res.output
    assert "internal error" not in res.output


@pytest.mark.parametrize("lam", ["0", "1", "1.5", "-0.1", "0.0", "1.0"])
def test_lambda_outside_open_unit_interval_exit_2(write_spec, lam):
    _, mats = read_modes(DI)
    text = spec_yaml("bad-lambda", 0.5, [mode_yaml(m) for m in mats]).replace("lambda: 0.5", f"lambda: {lam}")
    path = write_spec(text, "bad_lambda.yaml")
    res = _run(path)
    assert res.exit_code == 2, res.output
    assert "bad_lambda.yaml" in res.output and "design.lambda" in res.output, res.output


@pytest.mark.parametrize(
    ("spec", "mode", "matrix"),
    [("nonhurwitz_observer.yaml", "wrong_observer", "A - L C"),
     ("nonhurwitz_controller.yaml", "wrong_controller", "A - B K")],
)
def test_non_hurwitz_exit_1_names_mode_and_matrix(spec, mode, matrix):
    res = _run(BAD / spec)
    assert res.exit_code == 1, res.output
    _, mats = read_modes(BAD / spec)
    m = next(mm for mm in mats if mm.name == mode)
    M = m.F if matrix == "A - L C" else m.Acl
    top = max(np.linalg.eigvals(M).real)
    assert top >= 0  # the asset is what it claims
    line = next((ln for ln in res.output.splitlines() if f"'{mode}'" in ln and matrix in ln), None)
    assert line is not None and "Hurwitz" in line, res.output
    assert f"{top:.4g}" in line, line  # the offending eigenvalue, with its number
    # the healthy mode is not blamed
    assert not any("'soft'" in ln and "Hurwitz" in ln for ln in res.output.splitlines()), res.output


# --- 4. the paper's printed Section 5 gains for mode 1 ----------------------------------------------


PAPER_EPS = 0.1


def paper_mode1() -> Mats:
    return Mats("paper_mode1", np.array([[0.5, -1.0], [0.0, 0.5]]), np.array([[0.0], [1.0]]),
                np.array([[1.0, 0.0]]), np.array([[3.5], [-3.0]]), np.array([[-1.5, 2.5]]))


def printed_gains(m: Mats, eps: float) -> dict[str, Any]:
    """Section 5 as printed: Q = I Lyapunov P's; gamma_bar, nu_bar, rho_bar, mu_bar (no square root)."""
    Po = sla.solve_continuous_lyapunov(m.F.T, -np.eye(2))
    Pc = sla.solve_continuous_lyapunov(m.Acl.T, -np.eye(2))
    Po, Pc = 0.5 * (Po + Po.T), 0.5 * (Pc + Pc.T)
    qo = qc = 1.0  # lambda_min(I)
    a_o, a_c = qo / (2 * _lmax(Po)), qc / (2 * _lmax(Pc))
    g_o = 2 * _n2(Po @ m.L) ** 2 / qo
    g_c = 4 * _n2(Pc @ m.B @ m.K) ** 2 / qc * max(1.0, 1 / _lmin(Po))
    nu = 4 * g_c / _lmin(Po)
    return {
        "P_o": Po.tolist(), "P_c": Pc.tolist(), "weight": 4 * nu,
        "beta_o": a_o, "beta_c": a_c, "gamma_o": g_o, "gamma_c": g_c,
        "rho_o": (1 - 2 * eps) * _lmin(Po) / _n2(m.C) ** 2,
        "rho_c": min((1 - eps) * g_c, eps * a_c * _lmin(Pc)),
        "mu_o": (1 - eps) * a_o / ((1 + nu) * g_o),
        "mu_c": (1 - eps) * a_c / (2 * g_c),
    }


def test_paper_printed_gains_mode1_not_certified(write_spec):
    """lambda = eps: the printed thresholds carry (1 - eps) where D2 carries (1 - lambda)."""
    m, lam = paper_mode1(), PAPER_EPS
    given = printed_gains(m, PAPER_EPS)
    path = write_spec(spec_yaml("paper-printed-mode1", lam, [mode_yaml(m, given)]))
    d = cert_json(analyze(path, OPTS))
    Po, Pc, w = np.array(given["P_o"]), np.array(given["P_c"]), given["weight"]
    f = Filt(*(float(given[k]) for k in FILT_KEYS))
    g = recompute_gains(m, Po, Pc, w)
    assert w > g.nu_bar  # the printed weight is admissible (a_p > 0), so the filters are what fails
    conds = conditions(m, Po, Pc, w, g, f, lam)
    mine = {k: v for k, v in conds.items() if v[0] > v[1]}
    ks = decrease_coefficients(m, Po, Pc, w, g, f)
    failed = [c for c in d["checks"] if c["status"] == "failed"]
    msg = ("failing (recomputed): "
           + "; ".join(f"{k}: lhs {lhs:.6g} > rhs {rhs:.6g} (x{lhs / rhs:.3g})"
                       for k, (lhs, rhs) in mine.items())
           + f"\ndecrease coefficients: {ks}\ncertgen reasons:\n  " + "\n  ".join(d["reasons"]))
    assert d["verdict"] == "not-certified", msg
    assert "D3 (output)" in mine, msg
    # certgen fails exactly the D2-D3 conditions that fail here, with the same margins
    theirs = {c["name"].split(":")[0]: c for c in failed if c["name"].startswith(("D2", "D3"))}
    assert set(theirs) == set(mine), msg
    for k, c in theirs.items():
        assert c["mode"] == m.name
        assert c["worst_margin"] == pytest.approx(conds[k][1] - conds[k][0], rel=1e-6), (k, msg)
        assert any(r.startswith(f"mode '{m.name}': {k}") for r in d["reasons"]), msg
    # D3 (output) fails for every lambda in (0, 1): its lhs exceeds even a_c / 2
    assert conds["D3 (output)"][0] > g.a_c / 2, msg
    # and the V_c coefficient of the decrease turns negative (ERRATA.md, Section 5)
    assert ks["k_c"] < 0, msg
    assert any(f"mode '{m.name}'" in r and "coefficient of V_c" in r for r in d["reasons"]), msg
    assert d["tau_a_bound"] is None


# --- degenerate design: K = 0 on a Hurwitz plant ------------------------------------------------------


# Regression: with gamma_c = 0 the rho_c budget on V_o is w a_o / 2 (sampling.e_budget), not zero.
def test_designed_gains_pass_their_own_design_checks_when_feedback_is_zero():
    path = BAD / "zero_feedback.yaml"
    d = cert_json(analyze(path, OPTS))
    lam, mats = read_modes(path)
    Po, Pc, w, f = cert_mode(d, 0)
    ks = decrease_coefficients(mats[0], Po, Pc, w, recompute_gains(mats[0], Po, Pc, w), f)
    assert min(ks.values()) > 0  # the flow-set decrease the bound needs does hold
    failed = [c["name"] for c in d["checks"] if c["status"] == "failed"]
    assert not failed, failed


# --- 6. the min-bound objective: filters from one flow-set LMI per mode -------------------------------


@pytest.mark.parametrize("spec", LINEAR_SPECS, ids=lambda p: p.stem)
def test_min_bound_design_satisfies_the_flow_set_claim_independently(spec):
    """The LMI-designed rule (D1-D3 not used) must still satisfy the claim the bound rests on, recomputed
    in numpy from the certificate's numbers, on sampled points and in the exact worst case; and its bound
    must not be worse than the D1-D3 design's."""
    cert = analyze(spec, Options(points=1000, compare=False, objective="min-bound"))
    d = cert_json(cert)
    assert d["verdict"] == "certified", d["reasons"]
    assert d["objective"] == "min-bound"
    lam, mats = read_modes(spec)
    rate = lam * d["sampling"]["c0"]
    for i, m in enumerate(mats):
        Po, Pc, w, f = cert_mode(d, i)
        assert f.beta_o >= rate and f.beta_c >= rate
        N = worst_case_form(m, Po, Pc, w, f, rate)
        assert np.linalg.eigvalsh(N)[0] >= -PTOL * _n2(N), m.name
        x, e, dy, dz, eo, ec = flow_sample(m, f, 2000, seed=7 + i)
        s, sdot, size = flow_derivative(m, Po, Pc, w, f, x, e, dy, dz, eo, ec)
        assert float(np.max((sdot + rate * s) / size)) <= PTOL, m.name
    Ms = [np.block([[np.array(mc["P_c"]), np.zeros((len(mc["P_c"]), len(mc["P_o"])))],
                    [np.zeros((len(mc["P_o"]), len(mc["P_c"]))), mc["weight"] * np.array(mc["P_o"])]])
          for mc in d["modes"]]
    chi = max(chi_pairs(Ms), 1.0)
    # chi carries a relative 1e-9 round-up (bounds.exact_chi): an absolute 1e-8 in ln(chi)
    assert d["tau_a_bound"] == pytest.approx(math.log(chi) / rate, rel=1e-6, abs=1e-8 / rate)
    assert d["tau_a_bound"] >= math.log(chi) / rate * (1 - 1e-12)  # never rounded down
    assert d["tau_a_bound"] <= shipped(spec).tau_a_bound * (1 + 1e-9)
