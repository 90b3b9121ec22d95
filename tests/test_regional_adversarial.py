"""Adversarial review of regional certificates (issue 5): specs chosen to stress docs/derivations.md §9.

Independent evidence, never certgen's own evaluation:

* closed forms: the tolerated disturbance sqrt(a c* / (chi^N0 gamma)) and the regional ADT bound
  (ln chi / a) / (1 - chi^N0 gamma dbar^2 / (a c*)) recomputed from the certificate's numbers (1e-9
  relative), and a disturbance 2% above the limit is refused with exit 1;
* invariance under hostile inputs: a three-mode cascade with quadratic, bilinear and cubic terms, an
  asymmetric box, jumps J != I and N0 = 2, written out by hand in numpy and integrated by a batch RK4
  (step tau/400, local error far below the 1e-7 tolerance) from the boundary of the initial set, under N0
  greedy switches at t = 0+ followed by greedy periodic switching 1% above the bound, with the disturbance
  at its bound and its sign chosen to push V_sigma outward; V_sigma <= c* and the box hold within 1e-7,
  and the worst V_sigma / c* exceeds 0.99 (the signal does reach the boundary of the invariant set);
* the enclosures: the true increments f(z) - f(0) lie in the interval matrix of the enclosure times z at
  points of the asymmetric box and its faces (mean value along segments from the origin), for the cascade
  and for the sampled kind with w = e + d_z;
* the sampled kind: the hybrid closed loop (plant, observer, held y_d and z_d, filters, event rule and
  resampling at switches, all by hand; scipy's event location) from the boundary of the initial set keeps
  V_sigma + eta_o + eta_c <= c* and x, e, d_y, d_z in the box (1e-8 relative);
* two gaps the review found, now fixed: a sampled spec's region.disturbance is refused (exit 2), and a
  sampled spec's unbounded enclosure names the coordinates to bound.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.certificate import Certificate
from certgen.cli.app import app
from certgen.pipeline import Options, analyze
from tests.helpers import SPECS, vp_matrix

Arr = np.ndarray

CASCADE: dict[str, Any] = {
    "certgen": 1,
    "name": "adversarial-three-mode",
    "kind": "cascade",
    "design": {"objective": "min-bound"},
    "dwell": {"N0": 2},
    "region": {"box": {"x1": [-0.6, 1.0], "x2": [-1.0, 0.7], "e1": [-0.8, 0.6]}, "disturbance": 1e-9},
    "modes": [
        {"name": "quad", "f_c": ["x2", "-x1 - x2 + 0.4*x1**2 + e1"], "f_o": ["-e1 + 0.3*e1**2 + d1"]},
        {"name": "bilin", "f_c": ["-x1 + x2 - x1**3", "-x1 - 0.5*x2 + 0.2*x1*x2 + e1"],
         "f_o": ["-2*e1 + e1**3 + 0.5*d1"]},
        {"name": "slow", "f_c": ["-0.1*x1 + 0.5*x2 - 0.1*x1**3", "-0.5*x1 - 0.3*x2 - 0.2*x2**3 + 0.5*e1"],
         "f_o": ["-e1 + d1"]},
    ],
    "jumps": [
        {"from": "quad", "to": "bilin", "J_c": [[1.0, 0.2, 0.0], [0.0, 0.9, 0.1]], "J_o": [[0.8]]},
        {"from": "slow", "to": "quad", "J_c": [[0.9, 0.0, 0.0], [0.3, 1.0, 0.0]]},
    ],
}


def _s(*cols: Arr) -> Arr:
    return np.stack(cols, axis=1)


# the spec's vector fields, by hand (batch rows z = (x1, x2, e1), scalar d per row)
FIELDS: dict[str, Callable[[Arr, Arr], Arr]] = {
    "quad": lambda z, d: _s(z[:, 1], -z[:, 0] - z[:, 1] + 0.4 * z[:, 0] ** 2 + z[:, 2],
                            -z[:, 2] + 0.3 * z[:, 2] ** 2 + d),
    "bilin": lambda z, d: _s(-z[:, 0] + z[:, 1] - z[:, 0] ** 3,
                             -z[:, 0] - 0.5 * z[:, 1] + 0.2 * z[:, 0] * z[:, 1] + z[:, 2],
                             -2 * z[:, 2] + z[:, 2] ** 3 + 0.5 * d),
    "slow": lambda z, d: _s(-0.1 * z[:, 0] + 0.5 * z[:, 1] - 0.1 * z[:, 0] ** 3,
                            -0.5 * z[:, 0] - 0.3 * z[:, 1] - 0.2 * z[:, 1] ** 3 + 0.5 * z[:, 2], -z[:, 2] + d),
}
JUMPS = {("quad", "bilin"): np.array([[1.0, 0.2, 0.0], [0.0, 0.9, 0.1], [0.0, 0.0, 0.8]]),
         ("slow", "quad"): np.array([[0.9, 0.0, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 1.0]])}
COORDS = ["x1", "x2", "e1"]


def _write(tmp: Path, data: dict[str, Any], name: str) -> Path:
    out = tmp / name
    with out.open("w") as fh:
        YAML().dump(data, fh)
    return out


def _with_disturbance(d: float) -> dict[str, Any]:
    data = {**CASCADE, "region": {**CASCADE["region"], "disturbance": float(d)}}
    return data


def _M(cert: Certificate, i: int) -> Arr:
    return vp_matrix(cert, i)


@pytest.fixture(scope="module")
def probe(tmp_path_factory: pytest.TempPathFactory) -> Certificate:
    """The design at a negligible disturbance: it names the limit (the d terms are linear, so the
    enclosures, hence the design, do not depend on the bound)."""
    tmp = tmp_path_factory.mktemp("probe")
    return analyze(_write(tmp, _with_disturbance(1e-9), "probe.yaml"), Options(points=2000, compare=False))


@pytest.fixture(scope="module")
def near_limit(tmp_path_factory: pytest.TempPathFactory, probe: Certificate) -> Certificate:
    assert probe.region is not None and probe.region.disturbance_limit is not None
    tmp = tmp_path_factory.mktemp("near")
    d = 0.9 * probe.region.disturbance_limit
    return analyze(_write(tmp, _with_disturbance(d), "near.yaml"), Options(points=2000, compare=False))


def test_disturbance_limit_and_regional_bound_follow_the_closed_forms(probe: Certificate,
                                                                      near_limit: Certificate) -> None:
    for c in (probe, near_limit):
        assert c.verdict == "certified" and c.regional, c.reasons
        assert c.region is not None and c.a is not None and c.chi_bar is not None and c.tau_a_bound is not None
        chi, a, N0 = max(c.chi_bar, 1.0), c.a, c.N0
        gamma = max(m.gamma_p for m in c.modes)
        level, d = c.region.level, c.region.disturbance
        assert c.region.disturbance_limit == pytest.approx(math.sqrt(a * level / (chi**N0 * gamma)), rel=1e-9)
        slack = 1 - chi**N0 * gamma * d**2 / (a * level)
        assert c.tau_a_bound == pytest.approx(math.log(chi) / a / slack, rel=1e-9)
        # the invariance condition of §9 at the level, zeta -> ln(chi)/a: a (1 - zeta*/tau) c* >= chi^N0 gamma d^2
        assert a * (1 - math.log(chi) / a / c.tau_a_bound) * level >= chi**N0 * gamma * d**2 * (1 - 1e-9)
        assert c.region.initial_level == pytest.approx(level / chi**N0, rel=1e-12)
    assert near_limit.region is not None and probe.region is not None
    assert near_limit.region.disturbance_limit == pytest.approx(probe.region.disturbance_limit, rel=1e-6)
    # 0.9 of the limit: the bound grows by 1 / (1 - 0.81)
    assert near_limit.tau_a_bound == pytest.approx(probe.tau_a_bound / 0.19, rel=1e-6)  # type: ignore[operator]


def test_a_disturbance_two_percent_above_the_limit_is_refused(tmp_path: Path, probe: Certificate) -> None:
    # the CLI's exit 1 for this reason is pinned in tests/test_regional.py; here the numbers of the refusal
    assert probe.region is not None and probe.region.disturbance_limit is not None
    lim = probe.region.disturbance_limit
    cert = analyze(_write(tmp_path, _with_disturbance(1.02 * lim), "above.yaml"), Options(points=2000, compare=False))
    assert cert.verdict == "not-certified" and not cert.regional
    why = [r for r in cert.reasons if "too large for the region" in r]
    assert len(why) == 1 and f"{lim:.6g}" in why[0], cert.reasons  # the tolerated limit, as the probe computed it


class _Batch:
    """Batch RK4 of the hand-written cascade with hostile switching and an outward-pushing disturbance."""

    def __init__(self, cert: Certificate) -> None:
        assert cert.region is not None
        self.names = [m.name for m in cert.modes]
        self.M = np.stack([_M(cert, i) for i in range(len(self.names))])
        self.level = cert.region.level
        self.dbar = cert.region.disturbance
        box = cert.region.box
        self.lo = np.array([box[k][0] for k in COORDS])
        self.hi = np.array([box[k][1] for k in COORDS])

    def J(self, p: int, q: int) -> Arr:
        return JUMPS.get((self.names[p], self.names[q]), np.eye(3))

    def V(self, z: Arr, m: Arr) -> Arr:
        return np.einsum("bi,bij,bj->b", z, self.M[m], z)

    def rhs(self, z: Arr, m: Arr) -> Arr:
        out = np.empty_like(z)
        for k, name in enumerate(self.names):
            idx = np.nonzero(m == k)[0]
            if idx.size == 0:
                continue
            zz = z[idx]
            cands = [FIELDS[name](zz, np.full(idx.size, s * self.dbar)) for s in (-1.0, 1.0)]
            vd = [np.einsum("bi,ij,bj->b", zz, self.M[k], f) for f in cands]
            out[idx] = np.where((vd[1] > vd[0])[:, None], cands[1], cands[0])
        return out

    def switch(self, z: Arr, m: Arr) -> tuple[Arr, Arr]:
        """Every row jumps to the mode q != p with the largest V_q(J_pq z)."""
        best = np.full(z.shape[0], -np.inf)
        nz, nm = z.copy(), m.copy()
        for p, q in itertools.permutations(range(len(self.names)), 2):
            idx = np.nonzero(m == p)[0]
            zq = z[idx] @ self.J(p, q).T
            v = np.einsum("bi,ij,bj->b", zq, self.M[q], zq)
            sel = v > best[idx]
            nz[idx[sel]], nm[idx[sel]], best[idx[sel]] = zq[sel], q, v[sel]
        return nz, nm

    def ratios(self, z: Arr, m: Arr) -> tuple[float, float]:
        box = np.where(z > 0, z / self.hi, z / self.lo).max()
        return float((self.V(z, m) / self.level).max()), float(box)


def _boundary_states(cert: Certificate, rng: np.random.Generator, per_mode: int) -> tuple[Arr, Arr]:
    """Points with V_p = initial_level (1 - 1e-9): random, extreme along each coordinate, and the top
    generalised eigenvectors of every switch chain of length <= N0 (where V grows most)."""
    assert cert.region is not None
    level = cert.region.initial_level * (1 - 1e-9)
    names = [m.name for m in cert.modes]
    Z, modes = [], []
    for k in range(len(names)):
        M = _M(cert, k)
        R = np.linalg.cholesky(M).T
        u = rng.standard_normal((per_mode, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        dirs = list(np.linalg.solve(R, u.T).T)
        Minv = np.linalg.inv(M)
        dirs += [Minv[:, i] / math.sqrt(Minv[i, i]) for i in range(3)]
        for length in (1, 2):
            for chain in itertools.product(range(len(names)), repeat=length):
                seq = (k, *chain)
                if any(a == b for a, b in itertools.pairwise(seq)):
                    continue
                T = np.eye(3)
                for a, b in itertools.pairwise(seq):
                    T = JUMPS.get((names[a], names[b]), np.eye(3)) @ T
                N = T.T @ _M(cert, seq[-1]) @ T
                Rinv = np.linalg.inv(R)
                _, vecs = np.linalg.eigh(Rinv.T @ N @ Rinv)
                dirs.append(Rinv @ vecs[:, -1])
        for v in dirs:
            v = v / math.sqrt(v @ M @ v) * math.sqrt(level)
            Z += [v, -v]
            modes += [k, k]
    return np.array(Z), np.array(modes)


def test_hostile_switching_and_disturbance_keep_the_cascade_in_the_region(near_limit: Certificate) -> None:
    c = near_limit
    assert c.region is not None and c.tau_a_bound is not None and c.region.disturbance > 0
    sim = _Batch(c)
    z, m = _boundary_states(c, np.random.default_rng(3), 150)
    v0 = sim.V(z, m) / c.region.initial_level
    assert np.allclose(v0, 1 - 1e-9, rtol=1e-12, atol=0)
    worst_v, worst_b = sim.ratios(z, m)
    for _ in range(int(c.N0)):  # the chatter allowance spent at t = 0+
        z, m = sim.switch(z, m)
        wv, wb = sim.ratios(z, m)
        worst_v, worst_b = max(worst_v, wv), max(worst_b, wb)
    tau, sub = 1.01 * c.tau_a_bound, 400
    h = tau / sub
    for step in range(1, 3 * sub + 1):
        k1 = sim.rhs(z, m)
        k2 = sim.rhs(z + 0.5 * h * k1, m)
        k3 = sim.rhs(z + 0.5 * h * k2, m)
        k4 = sim.rhs(z + h * k3, m)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if step % sub == 0:
            z, m = sim.switch(z, m)
        wv, wb = sim.ratios(z, m)
        worst_v, worst_b = max(worst_v, wv), max(worst_b, wb)
    assert worst_v <= 1 + 1e-7, worst_v
    assert worst_b <= 1 + 1e-7, worst_b
    # not vacuous: the greedy switches at t = 0+ carry some state to within 1% of the invariant level
    assert worst_v > 0.99, worst_v


def _interval_times(lo: Arr, hi: Arr, v: Arr) -> tuple[Arr, Arr]:
    a, b = lo * v, hi * v
    return np.minimum(a, b).sum(axis=-1), np.maximum(a, b).sum(axis=-1)


def _box_points(rng: np.random.Generator, lo: Arr, hi: Arr, m: int) -> Arr:
    u = rng.uniform(lo, hi, (m, lo.size))
    k = m // 3
    u[:k] = np.where(rng.uniform(size=(k, lo.size)) < 0.5, lo, hi)  # corners, where x**2 terms are extreme
    return u


def test_cascade_enclosures_contain_the_true_increments_on_the_asymmetric_box(tmp_path: Path) -> None:
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    model = build_model(load_spec(_write(tmp_path, _with_disturbance(0.05), "encl.yaml")).spec)
    rng = np.random.default_rng(7)
    box = model.region.box  # type: ignore[attr-defined]
    lo = np.array([box[k][0] for k in COORDS])
    hi = np.array([box[k][1] for k in COORDS])
    tol = 1e-12
    for mode in model.modes:
        encl = {k: np.stack(mode.vertices(k)) for k in "ABFG"}
        bounds = {k: (v.min(axis=0), v.max(axis=0)) for k, v in encl.items()}
        z = _box_points(rng, lo, hi, 3000)
        d = rng.uniform(-0.05, 0.05, 3000)
        f = FIELDS[mode.name]
        z0 = z.copy()
        z0[:, 2] = 0.0
        pieces = (
            (f(z0, 0 * d)[:, :2], "A", z[:, :2]),  # f_c(x, 0) = A(.) x
            (f(z, 0 * d)[:, :2] - f(z0, 0 * d)[:, :2], "B", z[:, 2:]),  # f_c(x, e) - f_c(x, 0) = B(.) e
            (f(z, 0 * d)[:, 2:], "F", z[:, 2:]),  # f_o(e, 0) = F(.) e
            (f(z, d)[:, 2:] - f(z, 0 * d)[:, 2:], "G", d[:, None]),  # f_o(e, d) - f_o(e, 0) = G(.) d
        )
        for val, key, v in pieces:
            lo_k, hi_k = bounds[key]
            a, b = _interval_times(lo_k[None], hi_k[None], v[:, None, :])
            assert np.all(val >= a - tol) and np.all(val <= b + tol), (mode.name, key)


# --- the sampled kind -----------------------------------------------------------------------------

SAMPLED = SPECS / "sampled_regional.yaml"


def _sampled_fields() -> dict[str, dict[str, Callable[..., Arr]]]:
    """specs/sampled_regional.yaml by hand: plant f(x, u), output h(x), observer fo(z, u, y), control k(z)."""
    A, B, C = np.array([[0.0, 1.0], [-1.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    L, K = np.array([[3.0], [2.0]]), np.array([[1.0, 2.0]])
    return {
        "cubic": {"f": lambda x, u: np.array([x[1], -x[0] + 0.2 * x[0] ** 3 + u[0]]), "h": lambda x: x[:1],
                  "fo": lambda z, u, y: np.array([z[1] + 3 * (y[0] - z[0]),
                                                  -z[0] + 0.2 * y[0] ** 3 + u[0] + 2 * (y[0] - z[0])]),
                  "k": lambda z: np.array([-z[0] - 2 * z[1]])},
        "linear": {"f": lambda x, u: A @ x + B @ u, "h": lambda x: C @ x,
                   "fo": lambda z, u, y: A @ z + B @ u + L @ (y - C @ z), "k": lambda z: -K @ z},
    }


@pytest.fixture(scope="module")
def sampled_cert() -> Certificate:
    return analyze(SAMPLED, Options(points=2000, compare=False))


SAMPLED_ASYM: dict[str, Any] = {
    "certgen": 1, "name": "adversarial-sampled", "kind": "sampled-output-feedback", "design": {"lambda": 0.5},
    "region": {"box": {"x1": [-0.8, 1.0], "x2": [-1.0, 0.6], "e1": [-0.5, 0.4], "e2": [-0.4, 0.5],
                       "dy1": [-0.2, 0.3], "dz1": [-0.2, 0.2], "dz2": [-0.3, 0.2]}},
    "modes": [
        {"name": "quad", "plant": {"f": ["x2", "-x1 - 0.5*x2 + 0.3*x1**2 + u1"], "h": ["x1"]},
         "observer": {"f": ["z2 + 3*(y1 - z1)", "-z1 - 0.5*z2 + 0.3*y1**2 + u1 + 2*(y1 - z1)"]},
         "controller": {"k": ["-z1 - 2*z2"]}},
        {"name": "cubic", "plant": {"f": ["x2 - 0.1*x1**3", "-x1 + 0.2*x1**2 + u1"], "h": ["x1"]},
         "observer": {"f": ["z2 - 0.1*y1**3 + 2*(y1 - z1)", "-z1 + 0.2*y1**2 + u1 + 2*(y1 - z1)"]},
         "controller": {"k": ["-z1 - 2*z2 - 0.1*z1**3"]}},
    ],
}
ASYM_FIELDS: dict[str, dict[str, Callable[..., Arr]]] = {
    "quad": {"f": lambda x, u: np.array([x[1], -x[0] - 0.5 * x[1] + 0.3 * x[0] ** 2 + u[0]]), "h": lambda x: x[:1],
             "fo": lambda z, u, y: np.array([z[1] + 3 * (y[0] - z[0]),
                                             -z[0] - 0.5 * z[1] + 0.3 * y[0] ** 2 + u[0] + 2 * (y[0] - z[0])]),
             "k": lambda z: np.array([-z[0] - 2 * z[1]])},
    "cubic": {"f": lambda x, u: np.array([x[1] - 0.1 * x[0] ** 3, -x[0] + 0.2 * x[0] ** 2 + u[0]]),
              "h": lambda x: x[:1],
              "fo": lambda z, u, y: np.array([z[1] - 0.1 * y[0] ** 3 + 2 * (y[0] - z[0]),
                                              -z[0] + 0.2 * y[0] ** 2 + u[0] + 2 * (y[0] - z[0])]),
              "k": lambda z: np.array([-z[0] - 2 * z[1] - 0.1 * z[0] ** 3])},
}


def test_sampled_enclosures_contain_the_true_increments_with_w_boxed_as_e_plus_dz(tmp_path: Path) -> None:
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    model = build_model(load_spec(_write(tmp_path, SAMPLED_ASYM, "asym.yaml")).spec)
    box = SAMPLED_ASYM["region"]["box"]
    rng = np.random.default_rng(9)

    def rng_box(names: list[str], m: int) -> Arr:
        return _box_points(rng, np.array([box[k][0] for k in names]), np.array([box[k][1] for k in names]), m)

    m = 1500
    X, E, DZ, DY = rng_box(["x1", "x2"], m), rng_box(["e1", "e2"], m), rng_box(["dz1", "dz2"], m), rng_box(["dy1"], m)
    checked = 0
    for sm in model.sampled:
        f = ASYM_FIELDS[sm.name]
        assert sm.enclosure is not None
        boxes = {k: (np.array([[a for a, _ in row] for row in v]), np.array([[b for _, b in row] for row in v]))
                 for k, v in sm.enclosure.boxes.items()}

        def F(x: Arr, w: Arr, f: dict[str, Callable[..., Arr]] = f) -> Arr:
            return f["f"](x, f["k"](x + w))

        def phi(x: Arr, e: Arr, w: Arr, dy: Arr, f: dict[str, Callable[..., Arr]] = f) -> Arr:
            return f["fo"](x + e, f["k"](x + w), f["h"](x) + dy) - F(x, w)

        for i in range(m):
            x, e, dy = X[i], E[i], DY[i]
            w = e + DZ[i]  # u_d = k(z_d) = k(x + w): the enclosure's w ranges over box(e) + box(d_z)
            zero_w, zero_d = 0 * w, 0 * dy
            for val, key, v in ((F(x, zero_w), "A_c", x), (F(x, w) - F(x, zero_w), "B", w),
                                (phi(x, e, w, zero_d), "A_o", e),
                                (phi(x, e, w, dy) - phi(x, e, w, zero_d), "G", dy), (f["h"](x), "H", x)):
                a, b = _interval_times(*boxes[key], v)
                assert np.all(val >= a - 1e-12) and np.all(val <= b + 1e-12), (sm.name, key, x, e, w, dy)
                checked += 1
    assert checked == 2 * 5 * m


def _run_sampled(cert: Certificate, p: str, x0: Arr, e0: Arr, eta: float, switch_times: list[float],
                 T: float) -> tuple[float, float]:
    """The hybrid loop by hand: flows with held y_d, z_d; events |y - y_d|^2 = mu_o^2 eta_o (y_d := y),
    |z - z_d|^2 = mu_c^2 eta_c (z_d := z); at a switch to the mode with the largest V_q, both resampled."""
    from scipy.integrate import solve_ivp

    assert cert.region is not None and cert.sampling is not None
    fields = _sampled_fields()
    Ms = {m.name: _M(cert, i) for i, m in enumerate(cert.modes)}
    filt = {f.name: f for f in cert.sampling.modes}
    names = ["x1", "x2", "e1", "e2", "dy1", "dz1", "dz2"]
    lo = np.array([cert.region.box[k][0] for k in names])
    hi = np.array([cert.region.box[k][1] for k in names])
    level = cert.region.level

    def measure(s: Arr, p: str, yd: Arr, zd: Arr) -> tuple[float, float]:
        x, z = s[:2], s[2:4]
        v = np.concatenate([x, z - x])
        S = float(v @ Ms[p] @ v) + s[4] + s[5]
        errs = np.concatenate([x, z - x, yd - fields[p]["h"](x), zd - z])
        box = float(np.max(np.where(errs > 0, errs / hi, errs / lo)))
        return S / level, box

    s = np.concatenate([x0, x0 + e0, [eta, eta]])
    yd, zd = fields[p]["h"](x0), s[2:4].copy()
    worst = measure(s, p, yd, zd)
    t, k, times = 0.0, 0, [*switch_times, math.inf]
    while t < T:
        while times[k] <= t:
            x, z = s[:2], s[2:4]
            p = max((q for q in Ms if q != p), key=lambda q: float(np.concatenate([x, z - x]) @ Ms[q]
                                                                   @ np.concatenate([x, z - x])))
            yd, zd = fields[p]["h"](x), z.copy()
            k += 1
            worst = (max(worst[0], measure(s, p, yd, zd)[0]), max(worst[1], measure(s, p, yd, zd)[1]))
        t1, g, fl = min(T, times[k]), fields[p], filt[p]
        u = g["k"](zd)

        def rhs(_t: float, s: Arr, g: Any = g, fl: Any = fl, u: Arr = u, yd: Arr = yd, zd: Arr = zd) -> Arr:
            x, z = s[:2], s[2:4]
            y = g["h"](x)
            dy, dz = y - yd, z - zd
            return np.concatenate([g["f"](x, u), g["fo"](z, u, yd),
                                   [-fl.beta_o * s[4] + fl.rho_o * y @ y + fl.gamma_o * dy @ dy,
                                    -fl.beta_c * s[5] + fl.rho_c * z @ z / 4 + fl.gamma_c * dz @ dz]])

        def ev_o(_t: float, s: Arr, g: Any = g, fl: Any = fl, yd: Arr = yd) -> float:
            dy = g["h"](s[:2]) - yd
            return float(dy @ dy - fl.mu_o**2 * s[4])

        def ev_c(_t: float, s: Arr, fl: Any = fl, zd: Arr = zd) -> float:
            dz = s[2:4] - zd
            return float(dz @ dz - fl.mu_c**2 * s[5])

        for ev in (ev_o, ev_c):
            ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
        sol = solve_ivp(rhs, (t, t1), s, rtol=1e-10, atol=1e-14 * float(np.abs(s).max()), events=(ev_o, ev_c),
                        max_step=(t1 - t) / 2)
        for j in range(sol.y.shape[1]):
            r = measure(sol.y[:, j], p, yd, zd)
            worst = (max(worst[0], r[0]), max(worst[1], r[1]))
        s, t = sol.y[:, -1].copy(), float(sol.t[-1])
        if sol.status == 1:
            if sol.t_events[0].size:
                yd = g["h"](s[:2])
            if sol.t_events[1].size:
                zd = s[2:4].copy()
    return worst


def test_sampled_closed_loop_from_the_initial_boundary_stays_in_the_region(sampled_cert: Certificate) -> None:
    c = sampled_cert
    assert c.verdict == "certified" and c.region is not None and c.tau_a_bound is not None, c.reasons
    init = c.region.initial_level * (1 - 1e-9)
    rng = np.random.default_rng(4)
    worst_s, worst_b = 0.0, 0.0
    fast = 1.01 * c.tau_a_bound
    for i, p in enumerate(m.name for m in c.modes):
        M = _M(c, i)
        Minv = np.linalg.inv(M)
        dirs = [Minv[:, j] / math.sqrt(Minv[j, j]) for j in (0, 1)] + [rng.standard_normal(4)]
        for v, share in itertools.product(dirs, (0.999, 0.6)):
            v = v / math.sqrt(v @ M @ v) * math.sqrt(share * init)
            eta = (1 - share) * init / 2  # S(0) = V + eta_o + eta_c = initial level (1 - 1e-9)
            for times, T in (([0.0] + list(fast * np.arange(1, 120)), 119 * fast),  # at the bound
                             ([0.0, 0.4, 0.8, 1.2], 1.5)):  # slow switching: the event rule does the work
                s_, b_ = _run_sampled(c, p, v[:2], v[2:], eta, times, T)
                worst_s, worst_b = max(worst_s, s_), max(worst_b, b_)
    assert worst_s <= 1 + 1e-8, worst_s
    assert worst_b <= 1 + 1e-8, worst_b
    assert worst_s > 0.99, worst_s  # not vacuous: the greedy switch at t = 0+ reaches the invariant level


# --- gaps found by the review (fixed; these pin the fixes) ----------------------------------------------


def test_a_sampled_spec_with_a_disturbance_bound_is_refused(tmp_path: Path) -> None:
    from certgen.errors import SpecError

    data = YAML(typ="safe").load(SAMPLED.read_text())
    data["region"]["disturbance"] = 0.5
    with pytest.raises(SpecError, match="region.disturbance"):
        analyze(_write(tmp_path, data, "s.yaml"), Options(points=1000, compare=False))


def test_a_sampled_unbounded_coordinate_is_named(tmp_path: Path) -> None:
    data = YAML(typ="safe").load(SAMPLED.read_text())
    for k in ("dz1", "dz2"):
        del data["region"]["box"][k]
    data["modes"][0]["controller"]["k"] = ["-z1 - 2*z2 - 0.1*z1**3"]
    res = CliRunner().invoke(app, ["analyze", str(_write(tmp_path, data, "s.yaml")), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "dz1" in res.output
