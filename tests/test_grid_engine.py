"""The grid engines (generated C, numpy replay of the casadi graph, casadi itself) against plain numpy.

Each margin is written twice: as a casadi expression (what ``grid_evaluate`` compiles) and as an
independent numpy formula. Engines must reproduce the numpy values to 1e-12 relative (on the worst
value, on the witness and point by point), agree with each other on the witness, count nan margins,
and keep compiled artifacts out of the repository, named by the hash of their source.
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable

import casadi as ca
import numpy as np
import pytest

from certgen.check import grid as check
from certgen.check.grid import GRID_ENGINES, grid_evaluate
from tests.helpers import ROOT

RTOL = 1e-12
HAVE_GCC = check.compiler() is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC, reason="no gcc on PATH")


def sat_ca(s: object) -> object:
    return ca.fmin(1, ca.fmax(-1, s))


def sat_np(s: np.ndarray) -> np.ndarray:
    return np.minimum(1.0, np.maximum(-1.0, s))


# (id, dim, casadi margin, numpy margin of the same inequality); numpy gets the points as columns
CASES: list[tuple[str, int, Callable[[object], object], Callable[[np.ndarray], np.ndarray]]] = [
    # the paper's nonlinear mode 2 with u = -sat(x1) - 2 x1 - 2 x2, as -V' for V = x'Px
    ("paper-mode-2", 2,
     lambda w: -2 * ca.dot(w, ca.mtimes(ca.DM([[1.25, 0.25], [0.25, 0.375]]),
                                         ca.vertcat(w[1] + 0.25 * ca.fabs(w[0]),
                                                    sat_ca(w[0]) - sat_ca(w[0]) - 2 * w[0] - 2 * w[1]))),
     lambda x: -2 * (x[0] * (1.25 * (x[1] + 0.25 * np.abs(x[0])) + 0.25 * (-2 * x[0] - 2 * x[1]))
                     + x[1] * (0.25 * (x[1] + 0.25 * np.abs(x[0])) + 0.375 * (sat_np(x[0]) - sat_np(x[0])
                                                                              - 2 * x[0] - 2 * x[1])))),
    ("abs-min-max-tanh", 3,
     lambda w: ca.fmin(w[0], w[1]) * ca.fabs(w[2]) - ca.fmax(w[1], 0.5 * w[2]) * ca.tanh(w[0])
     + 3 * w[0] ** 2,
     lambda x: np.minimum(x[0], x[1]) * np.abs(x[2]) - np.maximum(x[1], 0.5 * x[2]) * np.tanh(x[0])
     + 3 * x[0] ** 2),
    ("sat-sign-smooth", 4,
     lambda w: sat_ca(w[0] - w[3]) * w[1] + ca.sign(w[2]) * ca.sqrt(w[0] ** 2 + 1) - ca.exp(-w[1] ** 2)
     + ca.sin(w[2]) * ca.cos(w[3]) + ca.fabs(w[3]) ** 3,
     lambda x: sat_np(x[0] - x[3]) * x[1] + np.sign(x[2]) * np.sqrt(x[0] ** 2 + 1) - np.exp(-x[1] ** 2)
     + np.sin(x[2]) * np.cos(x[3]) + np.abs(x[3]) ** 3),
    ("quadratic-5", 5,
     lambda w: -ca.dot(w, ca.mtimes(ca.DM(np.diag([1.0, 2.0, 3.0, 4.0, 5.0]) + 0.3), w)) + 0.5 * w[4] * w[0],
     lambda x: -np.einsum("in,ij,jn->n", x, np.diag([1.0, 2.0, 3.0, 4.0, 5.0]) + 0.3, x) + 0.5 * x[4] * x[0]),
]
IDS = [c[0] for c in CASES]


def points(dim: int, n: int, seed: int) -> np.ndarray:
    """Random points over six decades of radius, plus the edges: ties (min/max), +-1 (sat) and 0 (sign)."""
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((n, dim)) * 10.0 ** rng.uniform(-3, 3, (n, 1))
    g[: n // 10, 0] = g[: n // 10, -1]
    g[n // 10 : n // 5, 0] = rng.choice([-1.0, 1.0], n // 10)
    g[n // 5 : n // 4, 2 % dim] = 0.0
    return g


def reference(np_margin: Callable[[np.ndarray], np.ndarray], pts: np.ndarray) -> np.ndarray:
    return np_margin(pts.T) / (np.sum(pts**2, axis=1) + 1e-300)


def close(a: float, b: float) -> bool:
    return abs(a - b) <= RTOL * max(abs(b), 1e-300)


def repo_artifacts() -> set[str]:
    """Compiled or generated C files anywhere in the work tree (the virtualenv and .git aside)."""
    found = set()
    for top in ROOT.iterdir():
        if top.name in (".venv", ".git"):
            continue
        paths = [top] if top.is_file() else top.rglob("*")
        found |= {str(p) for p in paths if p.suffix in (".so", ".c", ".o")}
    return found


def engines() -> list[str]:
    return [e for e in GRID_ENGINES if e != "c" or HAVE_GCC]


@pytest.mark.parametrize("engine", ["c", "numpy", "casadi"])
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_worst_and_witness_match_numpy(case, engine):
    if engine == "c" and not HAVE_GCC:
        pytest.skip("no gcc on PATH")
    _, dim, ca_margin, np_margin = case
    pts = points(dim, 20_000, seed=dim)
    ref = reference(np_margin, pts)
    res = grid_evaluate(ca_margin, dim, pts, engine=engine)
    assert res.engine == engine and res.points == pts.shape[0] and res.nan_count == 0
    assert close(res.worst, float(ref.min())), (res.worst, ref.min())
    # the witness is a point of the grid and its own numpy margin is the worst one
    i = int(np.flatnonzero((pts == res.witness).all(axis=1))[0])
    assert close(float(ref[i]), float(ref.min()))
    assert res.rate > 0


@needs_gcc
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_c_engine_pointwise(case):
    """Point by point (a one-row grid returns that row's margin), against numpy to 1e-12 relative."""
    _, dim, ca_margin, np_margin = case
    pts = points(dim, 160, seed=100 + dim)
    ref = reference(np_margin, pts)
    bad = []
    for k in range(pts.shape[0]):
        res = grid_evaluate(ca_margin, dim, pts[k : k + 1], engine="c")
        if not close(res.worst, float(ref[k])):
            bad.append((k, res.worst, float(ref[k])))
    assert not bad, bad[:5]


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_engines_pick_the_same_witness(case):
    _, dim, ca_margin, _ = case
    pts = points(dim, 5_000, seed=7)
    results = [grid_evaluate(ca_margin, dim, pts, engine=e) for e in engines()]
    for r in results[1:]:
        assert np.array_equal(r.witness, results[0].witness)
        assert close(r.worst, results[0].worst)


def test_threaded_c_kernel_equals_serial(monkeypatch):
    if not HAVE_GCC:
        pytest.skip("no gcc on PATH")
    _, dim, ca_margin, np_margin = CASES[1]
    pts = points(dim, 600_000, seed=11)
    ref = reference(np_margin, pts)
    out = {}
    for threads in ("1", "3"):
        monkeypatch.setenv("CERTGEN_GRID_THREADS", threads)
        out[threads] = grid_evaluate(ca_margin, dim, pts, engine="c")
    assert out["1"].worst == out["3"].worst and np.array_equal(out["1"].witness, out["3"].witness)
    assert close(out["3"].worst, float(ref.min()))
    assert np.array_equal(out["3"].witness, pts[int(np.argmin(ref))])


def test_nan_margins_are_counted_not_hidden():
    """sqrt of a negative coordinate is nan: counted, and the worst is taken over the other points."""
    pts = points(2, 4_000, seed=3)
    ref = np.sqrt(np.where(pts[:, 0] >= 0, pts[:, 0], np.nan)) - pts[:, 1] ** 2
    ref = ref / (np.sum(pts**2, axis=1) + 1e-300)
    for engine in engines():
        res = grid_evaluate(lambda w: ca.sqrt(w[0]) - w[1] ** 2, 2, pts, engine=engine)
        assert res.nan_count == int(np.isnan(ref).sum()) > 0, engine
        assert close(res.worst, float(np.nanmin(ref))), engine


def test_auto_falls_back_without_gcc(monkeypatch):
    monkeypatch.setattr(check, "compiler", lambda: None)
    monkeypatch.setattr(check, "LIBS", {})
    monkeypatch.setattr(check, "C_MIN_WORK", 0.0)
    _, dim, ca_margin, np_margin = CASES[0]
    pts = points(dim, 3_000, seed=5)
    res = grid_evaluate(ca_margin, dim, pts)
    assert res.engine == "numpy"
    assert close(res.worst, float(reference(np_margin, pts).min()))
    with pytest.raises(ValueError, match="gcc"):
        grid_evaluate(ca_margin, dim, pts, engine="c")


def test_untranslated_operation_runs_on_casadi():
    """erf is outside the translated set: auto must use casadi and still be right (erf by scipy)."""
    from scipy.special import erf

    pts = points(2, 3_000, seed=9)
    res = grid_evaluate(lambda w: ca.erf(w[0]) * w[1], 2, pts)
    assert res.engine == "casadi"
    ref = erf(pts[:, 0]) * pts[:, 1] / (np.sum(pts**2, axis=1) + 1e-300)
    assert close(res.worst, float(ref.min()))
    with pytest.raises(ValueError, match="outside the translated set"):
        grid_evaluate(lambda w: ca.erf(w[0]) * w[1], 2, pts, engine="numpy")


@needs_gcc
def test_compiled_kernels_live_in_the_cache_keyed_by_source(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(check, "LIBS", {})
    before = repo_artifacts()
    pts = points(2, 100, seed=1)
    names = set()
    for c in (0.25, 0.5):
        grid_evaluate(lambda w, c=c: w[1] + c * ca.fabs(w[0]), 2, pts, engine="c")
        names = {p.name for p in (tmp_path / "certgen" / "grid").glob("*.so")}
    assert len(names) == 2  # one kernel per distinct generated source
    w = ca.SX.sym("w", 2)
    f = ca.Function("margin", [w], [(w[1] + 0.5 * ca.fabs(w[0])) / (ca.sumsqr(w) + 1e-300)])
    prog = check.translate(f, 2)
    assert prog is not None and "0x1.0000000000000p-1" in check.c_source(prog)
    import hashlib

    key = hashlib.sha256("\0".join([check.c_source(prog), *check.cflags(), *check.compiler()]).encode())
    assert f"grid_{key.hexdigest()[:32]}.so" in names
    assert repo_artifacts() == before


@pytest.mark.parametrize("engine", engines())
def test_memory_is_bounded_by_the_chunk(engine):
    """1e7 points: beyond the points themselves an engine holds at most a few chunks (< 256 MiB)."""
    if engine == "casadi":
        pytest.skip("casadi's VM runs at ~1e6 points/s; its chunking is exercised above")
    pts = np.random.default_rng(0).standard_normal((10_000_000, 2))
    _, dim, ca_margin, _ = CASES[0]
    tracemalloc.start()
    try:
        res = grid_evaluate(ca_margin, dim, pts, engine=engine)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert res.points == pts.shape[0]
    assert peak < 256 * 2**20, peak

