"""The paper's example (Zhang & Tanwani 2019, Section 5) end to end through the CLI.

Corrected spec (specs/zhang_tanwani_2019.yaml): certified, with the sampling rule and Theorem 2's bound,
and every number the bound is built from re-checked here in plain numpy/scipy from the certificate JSON
and the paper's printed data (copied by hand below, not read through certgen):

    mode 1: x' = A x + B u_d, y = x1, z' = A z + B u_d + L (y_d - z1), u = -K z,
            A = [[0.5, -1], [0, 0.5]], B = [0; 1], L = [3.5; -3], K = [-1.5, 2.5];
    mode 2: x1' = x2 + |x1|/4, x2' = sat(x1) + u_d, y = x1,
            z1' = z2 + |y_d|/4 + 2 (y_d - z1), z2' = sat(y_d) + u_d + 2 (y_d - z1),
            u = -sat(z1) - 2 z1 - 2 z2 (the paper prints +sat(z1); see the spec's header).

The as-printed transcription (tests/assets/zhang_tanwani_2019_as_printed.yaml) must be refused, with
reasons that name mode2, the failing condition and a witness; the witnesses are re-evaluated on the
printed vector field x1' = x2 + |x1|/4, x2' = sat(x1) + u, u = sat(x1) - 2 x1 - 2 x2.

Tolerances: bounds at a relative 1e-12 (they are closed forms of the certificate's own numbers) or
1e-9 (certgen's SAFETY factor); pointwise claims at a relative 1e-9 of the sum of the absolute values
of their terms.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla
from typer.testing import CliRunner

from certgen.cli.app import app
from tests.helpers import ASSETS, SPECS

PTOL = 1e-9
NUM = r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"


def sat(s: np.ndarray) -> np.ndarray:
    return np.clip(s, -1.0, 1.0)


def run(spec: Path, out: Path, *extra: str) -> tuple[int, str, dict[str, Any]]:
    res = CliRunner().invoke(app, ["analyze", str(spec), "--points", "2000", "-o", str(out), "--format", "json",
                                   *extra])
    files = list(out.glob("*.json"))
    assert len(files) == 1, res.output
    return res.exit_code, res.output, json.loads(files[0].read_text())


# the claims checked here are the certificate's own: the comparisons and the rule search (tested in
# test_tightness_sampled.py and test_petc.py on the same spec) are skipped
@pytest.fixture(scope="module")
def corrected(tmp_path_factory) -> tuple[int, str, dict[str, Any]]:
    return run(SPECS / "zhang_tanwani_2019.yaml", tmp_path_factory.mktemp("corrected"), "--no-compare")


@pytest.fixture(scope="module")
def corrected_d13(tmp_path_factory) -> tuple[int, str, dict[str, Any]]:
    """The D1-D3 design (the default is the threshold-floored LMI design, which D2 does not describe)."""
    # D2 is about the design's own numbers: the comparisons and the fixed-rate rule search are not needed
    return run(SPECS / "zhang_tanwani_2019.yaml", tmp_path_factory.mktemp("corrected_d13"), "--objective",
               "max-decay", "--no-compare")


@pytest.fixture(scope="module")
def printed(tmp_path_factory) -> tuple[int, str, dict[str, Any]]:
    return run(ASSETS / "zhang_tanwani_2019_as_printed.yaml", tmp_path_factory.mktemp("printed"), "--no-compare")


# --- the paper's vector fields, by hand ----------------------------------------------------------------

A1 = np.array([[0.5, -1.0], [0.0, 0.5]])
B1 = np.array([0.0, 1.0])
L1 = np.array([3.5, -3.0])
K1 = np.array([-1.5, 2.5])


def mode1(x: np.ndarray, z: np.ndarray, yd: np.ndarray, zd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ud = -zd @ K1
    xdot = x @ A1.T + np.outer(ud, B1)
    zdot = z @ A1.T + np.outer(ud, B1) + np.outer(yd - z[:, 0], L1)
    return xdot, zdot


def mode2(x: np.ndarray, z: np.ndarray, yd: np.ndarray, zd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ud = -sat(zd[:, 0]) - 2 * zd[:, 0] - 2 * zd[:, 1]
    xdot = np.stack([x[:, 1] + 0.25 * np.abs(x[:, 0]), sat(x[:, 0]) + ud], axis=1)
    zdot = np.stack([z[:, 1] + 0.25 * np.abs(yd) + 2 * (yd - z[:, 0]), sat(yd) + ud + 2 * (yd - z[:, 0])], axis=1)
    return xdot, zdot


FIELDS: dict[str, Callable[..., tuple[np.ndarray, np.ndarray]]] = {"mode1": mode1, "mode2": mode2}


def printed_closed_loop(x: np.ndarray) -> np.ndarray:
    u = sat(x[0]) - 2 * x[0] - 2 * x[1]
    return np.array([x[1] + 0.25 * abs(x[0]), sat(x[0]) + u])


def by_name(rows: list[dict[str, Any]], name: str) -> dict[str, Any]:
    return next(r for r in rows if r["name"] == name)


# --- corrected: certified ------------------------------------------------------------------------------


def test_corrected_spec_certifies_both_modes_and_prints_the_rule_and_bound(corrected) -> None:
    code, output, cert = corrected
    assert code == 0, output
    assert cert["verdict"] == "certified" and cert["reasons"] == []
    assert [m["name"] for m in cert["modes"]] == ["mode1", "mode2"]
    assert [m["name"] for m in cert["sampling"]["modes"]] == ["mode1", "mode2"]
    assert not [c for c in cert["checks"] if c["status"] == "failed"]
    assert "Theorem 2" in cert["theorem"]
    printed_bound = re.search(rf"certified ADT bound[^:]*: tau_a > ({NUM})", output)  # the headline, not the rule line
    assert printed_bound, output
    assert float(printed_bound.group(1)) == pytest.approx(cert["tau_a_bound"], rel=1e-5)
    assert "Event rule" in output
    for m in cert["sampling"]["modes"]:
        # the printed thresholds are the certificate's, to the 6 digits printed
        line = re.search(rf"mode {m['name']}:.*send y when \|y - y_d\| >= ({NUM}) sqrt\(eta_o\)", output)
        assert line, output
        assert float(line.group(1)) == pytest.approx(m["mu_o"], rel=1e-5)


def test_theorem2_bound_is_the_closed_form_of_the_certified_constants(corrected) -> None:
    """tau_a > zeta*/lambda = ln(max(chi, 1)) / (lambda c0) with c0 = min_p c0_p, and chi at least
    sup V_q/V_p (the top generalised eigenvalue of (M_q, M_p), M_p = blkdiag(P_c, w P_o), p != q)."""
    _, _, cert = corrected
    s = cert["sampling"]
    lam, c0 = s["lambda"], s["c0"]
    assert 0 < lam < 1 and c0 > 0
    assert c0 == pytest.approx(min(m["c0_p"] for m in s["modes"]), rel=1e-12)
    M = {m["name"]: sla.block_diag(np.array(m["P_c"]), m["weight"] * np.array(m["P_o"])) for m in cert["modes"]}
    sup = max(float(sla.eigh(M[q], M[p], eigvals_only=True).max()) for p in M for q in M if p != q)
    assert cert["chi_bar"] >= sup * (1 - 1e-9)
    assert cert["chi_bar"] <= sup * (1 + 1e-6)  # not needlessly loose either
    assert s["zeta_star"] == pytest.approx(math.log(max(cert["chi_bar"], 1.0)) / c0, rel=1e-12)
    assert cert["tau_a_bound"] == pytest.approx(s["zeta_star"] / lam, rel=1e-12)
    assert cert["tau_a_bound"] >= math.log(max(cert["chi_bar"], 1.0)) / (lam * c0)  # rounded up, never down


def test_emitted_thresholds_satisfy_D2(corrected_d13) -> None:
    """D2 (quadratic, errata fixed): (w gamma_o + gamma_o^f) mu_o^2 <= (1 - lambda) beta_o and
    (gamma_c_d + gamma_c^f) mu_c^2 <= (1 - lambda) beta_c, from the D1-D3 certificate's numbers."""
    code, output, cert = corrected_d13
    assert code == 0 and cert["objective"] == "max-decay", output
    lam = cert["sampling"]["lambda"]
    for g in cert["modes"]:
        f = by_name(cert["sampling"]["modes"], g["name"])
        assert (g["weight"] * g["gamma_o"] + f["gamma_o"]) * f["mu_o"] ** 2 <= (1 - lam) * f["beta_o"] * (1 + 1e-12)
        assert (g["gamma_c_d"] + f["gamma_c"]) * f["mu_c"] ** 2 <= (1 - lam) * f["beta_c"] * (1 + 1e-12)
        assert min(f["mu_o"], f["mu_c"], f["beta_o"], f["beta_c"]) > 0


def flow_margin(cert: dict[str, Any], mode: str, w: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """-rate S - S' with S = V_p + eta_o + eta_c along the paper's loop (rows of w:
    x1, x2, e1, e2, d_y, d_z1, d_z2, s_o, s_c; eta = s^2), and the absolute size of its terms."""
    g, f = by_name(cert["modes"], mode), by_name(cert["sampling"]["modes"], mode)
    Po, Pc, wt = np.array(g["P_o"]), np.array(g["P_c"]), g["weight"]
    x, e, dy, dz, so, sc = w[:, 0:2], w[:, 2:4], w[:, 4], w[:, 5:7], w[:, 7], w[:, 8]
    z = x + e
    xdot, zdot = FIELDS[mode](x, z, x[:, 0] + dy, z + dz)
    edot = zdot - xdot

    def q(a: np.ndarray, M: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.einsum("ij,jk,ik->i", a, M, b)

    terms = [-rate * wt * q(e, Po, e), -rate * q(x, Pc, x), -rate * so**2, -rate * sc**2,
             -2 * wt * q(e, Po, edot), -2 * q(x, Pc, xdot),
             f["beta_o"] * so**2, -f["rho_o"] * x[:, 0] ** 2, -f["gamma_o"] * dy**2,
             f["beta_c"] * sc**2, -f["rho_c"] * np.sum(z**2, axis=1) / 4, -f["gamma_c"] * np.sum(dz**2, axis=1)]
    return sum(terms), sum(np.abs(t) for t in terms)


def test_flow_set_decrease_holds_at_fresh_points(corrected) -> None:
    """The claim Theorem 2's rate rests on, at 10^5 points per mode that certgen did not sample: (x, e)
    over six decades with a tenth at the kinks of abs and sat, eta over six more, half of the d's on
    the event boundary |d_y| = mu_o sqrt(eta_o), |d_z| = mu_c sqrt(eta_c)."""
    _, _, cert = corrected
    rate = cert["sampling"]["lambda"] * cert["sampling"]["c0"]
    rng = np.random.default_rng(7)
    m = 100_000
    for mode in ("mode1", "mode2"):
        f = by_name(cert["sampling"]["modes"], mode)
        xe = rng.standard_normal((m, 4)) * 10 ** rng.uniform(-3, 3, (m, 1))
        kink = rng.choice(m, m // 10, replace=False)
        xe[kink, 0] = rng.choice([0.0, 1.0, -1.0, 1e-9, 1 - 1e-9], kink.size)
        r = np.linalg.norm(xe, axis=1)
        so, sc = r * 10 ** rng.uniform(-3, 3, m), r * 10 ** rng.uniform(-3, 3, m)
        edge = rng.uniform(size=m) < 0.5
        dy = f["mu_o"] * so * np.where(edge, rng.choice([-1.0, 1.0], m), rng.uniform(-1, 1, m))
        u = rng.standard_normal((m, 2))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        dz = u * (f["mu_c"] * sc * np.where(edge, 1.0, np.sqrt(rng.uniform(size=m))))[:, None]
        w = np.concatenate([xe, dy[:, None], dz, so[:, None], sc[:, None]], axis=1)
        margin, size = flow_margin(cert, mode, w, rate)
        i = int(np.argmin(margin / size))
        assert np.all(margin >= -PTOL * size), (mode, w[i], margin[i] / size[i])


def test_switch_bound_holds_at_random_points(corrected) -> None:
    """At a switch (x, e) is kept and both channels are resampled, so S+ <= chi S needs V_q <= chi V_p."""
    _, _, cert = corrected
    rng = np.random.default_rng(8)
    xe = rng.standard_normal((50_000, 4)) * 10 ** rng.uniform(-3, 3, (50_000, 1))
    V = {}
    for g in cert["modes"]:
        Pc, Po = np.array(g["P_c"]), np.array(g["P_o"])
        V[g["name"]] = (np.einsum("ij,jk,ik->i", xe[:, :2], Pc, xe[:, :2])
                        + g["weight"] * np.einsum("ij,jk,ik->i", xe[:, 2:], Po, xe[:, 2:]))
    chi = max(cert["chi_bar"], 1.0)
    assert np.all(V["mode1"] <= chi * V["mode2"] * (1 + PTOL))
    assert np.all(V["mode2"] <= chi * V["mode1"] * (1 + PTOL))


# --- as printed: refused, with witnesses ----------------------------------------------------------------


def test_printed_spec_is_refused_naming_mode2_and_the_condition(printed) -> None:
    code, output, cert = printed
    assert code == 1, output
    assert cert["verdict"] == "not-certified" and cert["tau_a_bound"] is None
    assert cert["reasons"] and all("mode 'mode2'" in r for r in cert["reasons"])
    assert not any("mode1" in r for r in cert["reasons"])
    assert any("Hurwitz" in r or "eigenvalue" in r for r in cert["reasons"])
    assert any("equilibrium" in r for r in cert["reasons"])
    for r in cert["reasons"]:
        assert r in output  # the terminal shows the same reasons


def _point(reason: str) -> np.ndarray:
    m = re.search(rf"x1 = ({NUM}), x2 = ({NUM})", reason)
    assert m, reason
    return np.array([float(m.group(1)), float(m.group(2))])


def test_printed_equilibrium_witness_holds_in_numpy(printed) -> None:
    """A second equilibrium of the unsampled loop rules out global asymptotic stability. By hand it is
    (4/3, -1/3): x2 = -x1/4 and, for x1 > 1, 2 - 2 x1 - 2 x2 = 0."""
    _, _, cert = printed
    reasons = [r for r in cert["reasons"] if "equilibrium" in r]
    assert reasons
    for r in reasons:
        x = _point(r)  # as printed in the reason (12 significant digits)
        assert np.linalg.norm(printed_closed_loop(x)) < 1e-9
        assert np.linalg.norm(x) > 1e-3
    wit = [c["witness"] for c in cert["checks"] if c["status"] == "failed" and "equilibrium" in c["name"]]
    assert wit
    for w in wit:
        x = np.array([w["x1"], w["x2"]])
        assert np.linalg.norm(printed_closed_loop(x)) < 1e-12
        assert x == pytest.approx([4 / 3, -1 / 3], abs=1e-9)


def test_printed_jacobian_witness_holds_in_numpy(printed) -> None:
    """For 0 < x1 < 1 the printed loop is linear with the matrix [[1/4, 1], [0, -2]] (eigenvalue +1/4)."""
    _, _, cert = printed
    reasons = [r for r in cert["reasons"] if "eigenvalue" in r and "x1 =" in r]
    assert reasons
    for r in reasons:
        x = _point(r)
        h = 1e-7
        J = np.stack([(printed_closed_loop(x + h * ej) - printed_closed_loop(x - h * ej)) / (2 * h)
                      for ej in np.eye(2)], axis=1)
        lam = np.linalg.eigvals(J)
        assert lam.real.max() > 0
        assert lam.real.max() == pytest.approx(0.25, abs=1e-6)
        quoted = re.search(rf"eigenvalue \(?({NUM})", r)
        assert quoted and float(quoted.group(1)) == pytest.approx(lam.real.max(), abs=1e-5)
