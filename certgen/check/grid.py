"""Check stage: every inequality the certificate relies on, by eigenvalues and on sampled points.

Grid checks evaluate the *real* vector field: the margin is built as a casadi expression and its
instruction list runs through one of three engines (``grid_evaluate``): C generated from it and
compiled with gcc (large grids, or when a kernel is cached), the same instructions replayed in numpy
(chunks of at most 64 MiB), or casadi's own evaluator for operations outside the translated set. The
engine goes into the check's detail, the rate (points/s) into the report footer. A NaN margin fails
the check. A margin is
``rhs - lhs`` of the inequality divided by |w|^2 (w the sampled point), which makes margins
comparable across radii; a check fails when its worst margin is below ``-TOL``. Points: spheres of radii
1e-3 ... 1e3, a box, and the coordinate axes, from a fixed seed (determinism). Status words: eigenvalue
and grid checks are ``passed`` (floating point, no rigorous error bound), violations are ``failed`` with
the witness.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from certgen.certificate import Check
from certgen.numeric import TOL, Array

RADII = (1e-3, 1e-1, 1.0, 1e1, 1e3)
CHUNK = 4096
DEFAULT_POINTS = 20_000

# casadi expressions are Any at this boundary: SX, MX or DM depending on the caller
_Rhs = Callable[[Any, Any], Any]  # a casadi builder of a right-hand side, e.g. (x, e) -> x'


def sample_points(dim: int, count: int, seed: int = 0) -> Array:
    """Deterministic sample of ``count`` points in R^dim: spheres of several radii, a box, the axes."""
    rng = np.random.default_rng(seed)
    axes = np.concatenate([np.eye(dim), -np.eye(dim)], axis=0)
    n_sphere = max(count - axes.shape[0], len(RADII)) * 4 // 5
    n_box = max(count - axes.shape[0] - n_sphere, 1)
    g = rng.standard_normal((n_sphere, dim))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    radii = np.array(RADII)[np.arange(n_sphere) % len(RADII)]
    box = rng.uniform(-10.0, 10.0, (n_box, dim))
    return np.concatenate([axes, g * radii[:, None], box], axis=0)


@dataclass(frozen=True)
class GridResult:
    """Outcome of one grid evaluation.

    Attributes
    ----------
    worst:
        The smallest margin over the points whose margin is a number (``nan`` when none is).
    witness:
        The first point (row of ``pts``) that attains ``worst``.
    points:
        Number of points evaluated.
    engine:
        Which evaluator ran: ``c`` (generated C, compiled with gcc), ``numpy`` (the casadi expression
        graph replayed with numpy ufuncs) or ``casadi`` (casadi's virtual machine through ``Function.map``).
    rate:
        Points per second of the whole call, code generation and compilation included.
    nan_count:
        Points whose margin is ``nan`` (``worst`` ignores them; a caller should treat any as a failure).
    """

    worst: float
    witness: Array
    points: int
    engine: str = "casadi"
    rate: float = 0.0
    nan_count: int = 0


#: grid engines, fastest first; ``auto`` picks the first one that applies (see :func:`grid_evaluate`)
GRID_ENGINES = ("c", "numpy", "casadi")
#: ``auto`` compiles C only when points x instructions exceeds this (~0.05 s of numpy-engine work; gcc
#: takes 0.1-0.3 s once, after which the cached kernel serves every later run of the same margin)
C_MIN_WORK = 5e7
#: the C engine handles graphs up to this many instructions (gcc -O3 time grows with the function body)
C_MAX_INSTRUCTIONS = 50_000
#: rows per call into the C library, and the threshold above which the call is split over cores
C_SUPER_CHUNK = 1 << 20
#: bytes of intermediate values the numpy engine may hold at once (its chunk is sized from this)
NUMPY_BUDGET = 64 << 20

# casadi opcode name -> C expression over {a} (and {b}) and numpy callable. Only these opcodes are
# translated; a graph with any other opcode runs on casadi itself. fmin/fmax are written as selects
# with C99 fmin/fmax semantics for nan (return the other operand) because gcc vectorises selects but
# not calls; sign follows casadi_sign (0 and nan map to themselves); if_else_zero follows casadi's
# "(c ? x : 0)" where nan counts as true.
_C_OPS: dict[str, str] = {
    "ASSIGN": "{a}", "NEG": "(-{a})", "SQ": "({a}*{a})", "TWICE": "(2.*{a})", "INV": "(1./{a})",
    "FABS": "fabs({a})", "SQRT": "sqrt({a})", "EXP": "exp({a})", "LOG": "log({a})", "SIN": "sin({a})",
    "COS": "cos({a})", "TAN": "tan({a})", "ASIN": "asin({a})", "ACOS": "acos({a})", "ATAN": "atan({a})",
    "SINH": "sinh({a})", "COSH": "cosh({a})", "TANH": "tanh({a})", "ASINH": "asinh({a})",
    "ACOSH": "acosh({a})", "ATANH": "atanh({a})", "FLOOR": "floor({a})", "CEIL": "ceil({a})",
    "LOG1P": "log1p({a})", "EXPM1": "expm1({a})", "NOT": "(double)(!{a})",
    "SIGN": "({a} < 0. ? -1. : ({a} > 0. ? 1. : {a}))",
    "ADD": "({a}+{b})", "SUB": "({a}-{b})", "MUL": "({a}*{b})", "DIV": "({a}/{b})",
    "POW": "pow({a},{b})", "CONSTPOW": "pow({a},{b})", "ATAN2": "atan2({a},{b})",
    "FMOD": "fmod({a},{b})", "COPYSIGN": "copysign({a},{b})", "HYPOT": "hypot({a},{b})",
    "FMIN": "(({b} != {b} || {a} < {b}) ? {a} : {b})", "FMAX": "(({b} != {b} || {a} > {b}) ? {a} : {b})",
    "LT": "(double)({a}<{b})", "LE": "(double)({a}<={b})", "EQ": "(double)({a}=={b})",
    "NE": "(double)({a}!={b})", "AND": "(double)({a}&&{b})", "OR": "(double)({a}||{b})",
    "IF_ELSE_ZERO": "({a} ? {b} : 0.)",
}
_BINARY = frozenset({"ADD", "SUB", "MUL", "DIV", "POW", "CONSTPOW", "ATAN2", "FMOD", "COPYSIGN", "HYPOT",
                     "FMIN", "FMAX", "LT", "LE", "EQ", "NE", "AND", "OR", "IF_ELSE_ZERO"})


def _np_ops() -> dict[str, Callable[..., object]]:
    def as_float(fn: Callable[..., object]) -> Callable[..., object]:
        return lambda *xs: np.asarray(fn(*xs), dtype=np.float64)

    def sign(a: object) -> object:
        a = np.asarray(a, dtype=np.float64)
        return np.where(a < 0, -1.0, np.where(a > 0, 1.0, a))

    return {
        "ASSIGN": np.positive, "NEG": np.negative, "SQ": lambda a: np.multiply(a, a),
        "TWICE": lambda a: np.multiply(2.0, a), "INV": lambda a: np.divide(1.0, a), "FABS": np.fabs,
        "SQRT": np.sqrt, "EXP": np.exp, "LOG": np.log, "SIN": np.sin, "COS": np.cos, "TAN": np.tan,
        "ASIN": np.arcsin, "ACOS": np.arccos, "ATAN": np.arctan, "SINH": np.sinh, "COSH": np.cosh,
        "TANH": np.tanh, "ASINH": np.arcsinh, "ACOSH": np.arccosh, "ATANH": np.arctanh,
        "FLOOR": np.floor, "CEIL": np.ceil, "LOG1P": np.log1p, "EXPM1": np.expm1,
        "NOT": as_float(np.logical_not), "SIGN": sign,
        "ADD": np.add, "SUB": np.subtract, "MUL": np.multiply, "DIV": np.divide, "POW": np.power,
        "CONSTPOW": np.power, "ATAN2": np.arctan2, "FMOD": np.fmod, "COPYSIGN": np.copysign,
        "HYPOT": np.hypot, "FMIN": np.fmin, "FMAX": np.fmax,
        "LT": as_float(np.less), "LE": as_float(np.less_equal), "EQ": as_float(np.equal),
        "NE": as_float(np.not_equal), "AND": as_float(np.logical_and), "OR": as_float(np.logical_or),
        "IF_ELSE_ZERO": lambda c, x: np.where(np.not_equal(c, 0.0), x, 0.0),
    }


@dataclass(frozen=True)
class Program:
    """A scalar casadi SX function of one dense vector, as straight-line code over numbered slots.

    ``ops`` rows are ``(name, out, in0, in1, value)``: ``CONST`` sets slot ``out`` to ``value``,
    ``INPUT`` loads coordinate ``in0``, every other name applies that casadi operation.
    """

    dim: int
    ops: tuple[tuple[str, int, int, int, float], ...]
    nslots: int
    result: int


def translate(f: Any, dim: int) -> Program | None:
    """The instruction list of ``f`` (casadi's SXFunction introspection), or None if not translatable."""
    import casadi as ca

    known = (*_C_OPS, "CONST", "INPUT", "OUTPUT")
    names = {getattr(ca, f"OP_{n}"): n for n in known if hasattr(ca, f"OP_{n}")}
    ops: list[tuple[str, int, int, int, float]] = []
    result = -1
    for k in range(f.n_instructions()):
        name = names.get(f.instruction_id(k))
        ins = [int(i) for i in f.instruction_input(k)]
        outs = [int(o) for o in f.instruction_output(k)]
        if name is None:
            return None
        if name == "OUTPUT":
            if outs != [0, 0] or result >= 0:
                return None
            result = ins[0]
        elif name == "CONST":
            value = float(f.instruction_constant(k))
            ops.append(("CONST", outs[0], -1, -1, value))
        elif name == "INPUT":
            if ins[0] != 0 or not 0 <= ins[1] < dim:
                return None
            ops.append(("INPUT", outs[0], ins[1], -1, 0.0))
        else:
            ops.append((name, outs[0], ins[0], ins[1] if name in _BINARY else -1, 0.0))
    if result < 0:
        return None
    nslots = 1 + max([result, *(o for _, o, _, _, _ in ops)])
    return Program(dim, tuple(ops), nslots, result)


def _c_literal(x: float) -> str:
    if np.isnan(x):
        return "NAN"
    if np.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    return float.hex(x)


def c_source(prog: Program) -> str:
    """C for ``certgen_grid``: worst margin, its index and the nan count over n rows (row-major pts).

    Rows are copied block by block into a coordinate-major buffer so the straight-line body runs as a
    vectorised loop with unit-stride loads; the reduction keeps the first index of the minimum.
    """
    dim = prog.dim
    blk = max(8, min(256, 4096 // max(dim, 1)) // 8 * 8)
    body = []
    for name, out, i0, i1, value in prog.ops:
        if name == "CONST":
            rhs = _c_literal(value)
        elif name == "INPUT":
            rhs = f"buf[{i0 * blk} + j]"
        else:
            rhs = _C_OPS[name].format(a=f"a{i0}", b=f"a{i1}")
        body.append(f"      a{out} = {rhs};")
    decl = ", ".join(f"a{s}" for s in range(prog.nslots))
    lines = "\n".join(body)
    return f"""/* generated by certgen.check.cascade for one grid margin; do not edit */
#include <math.h>
#define DIM {dim}
#define BLK {blk}
int certgen_grid(const double* restrict pts, long n, double* worst, long* arg, long* nans) {{
  double buf[DIM * BLK], val[BLK];
  double best = INFINITY;
  long ib = -1, nn = 0;
  for (long s = 0; s < n; s += BLK) {{
    long m = n - s < BLK ? n - s : BLK;
    for (long j = 0; j < m; ++j)
      for (long k = 0; k < DIM; ++k) buf[k * BLK + j] = pts[(s + j) * DIM + k];
#pragma omp simd
    for (long j = 0; j < m; ++j) {{
      double {decl};
{lines}
      val[j] = a{prog.result};
    }}
    for (long j = 0; j < m; ++j) {{
      double v = val[j];
      if (v != v) ++nn;
      else if (ib < 0 || v < best) {{ best = v; ib = s + j; }}
    }}
  }}
  *worst = best; *arg = ib; *nans = nn;
  return 0;
}}
"""


def _cache_dir() -> str | None:
    """The kernels' private cache directory (:func:`certgen.numeric.cachedir.private_cache_dir`), or None."""
    from certgen.numeric.cachedir import private_cache_dir

    return private_cache_dir("grid")


_COMPILER: list[tuple[str, str] | None] = []


def compiler() -> tuple[str, str] | None:
    """(gcc path, version) once per process, or None when no working gcc is on PATH."""
    import shutil
    import subprocess

    if not _COMPILER:
        cc = shutil.which("gcc") or shutil.which("cc")
        found: tuple[str, str] | None = None
        if cc is not None:
            try:
                ver = subprocess.run([cc, "-dumpfullversion", "-dumpversion"], capture_output=True,
                                     text=True, timeout=30, check=True).stdout.strip()
                found = (cc, ver)
            except (OSError, subprocess.SubprocessError):
                found = None
        _COMPILER.append(found)
    return _COMPILER[0]


def cflags() -> list[str]:
    """-O3 without fast-math or contraction, so every operation rounds as in casadi; AVX2 when present."""
    import platform

    flags = ["-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno", "-ffp-contract=off", "-fopenmp-simd"]
    if platform.machine() in ("x86_64", "AMD64"):
        try:
            with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
                cpu_flags = next((ln.split(":", 1)[1].split() for ln in fh if ln.startswith("flags")), [])
        except OSError:
            cpu_flags = []
        if "avx2" in cpu_flags:
            flags.append("-mavx2")
    return flags


#: compiled kernels loaded in this process, keyed by the sha256 of source, flags and compiler
LIBS: dict[str, Callable[..., int]] = {}
_FAILED: set[str] = set()  # kernels gcc could not build: not retried in this process
_PRIVATE: list[str] = []  # a per-process directory, when no cache directory is usable


def _private_dir() -> str:
    import atexit
    import shutil
    import tempfile

    if not _PRIVATE:
        _PRIVATE.append(tempfile.mkdtemp(prefix="certgen-grid-"))
        atexit.register(shutil.rmtree, _PRIVATE[0], True)
    return _PRIVATE[0]


def _c_kernel(prog: Program, compile_ok: bool) -> Callable[..., int] | None:
    """The compiled ``certgen_grid`` for ``prog``, from the cache or (if ``compile_ok``) built now.

    The library file is named by the sha256 of the source, flags and compiler, so a cached file is
    never stale; it is written under a temporary name and renamed, so readers never see half a file.
    """
    import ctypes
    import hashlib
    import os
    import subprocess
    import tempfile

    cc = compiler()
    if cc is None or prog.dim > 1024 or len(prog.ops) > C_MAX_INSTRUCTIONS:
        return None
    src = c_source(prog)
    flags = cflags()
    key = hashlib.sha256("\0".join([src, *flags, *cc]).encode()).hexdigest()
    if key in LIBS:
        return LIBS[key]
    if key in _FAILED:
        return None
    cache = _cache_dir()
    if cache is None:
        if not compile_ok:
            return None
        cache = _private_dir()
    lib_path = os.path.join(cache, f"grid_{key[:32]}.so")
    if not os.path.exists(lib_path):
        if not compile_ok:
            return None
        fd, c_path = tempfile.mkstemp(suffix=".c", dir=cache)
        tmp_lib = c_path[:-2] + ".so"
        try:
            with os.fdopen(fd, "w", encoding="ascii") as fh:
                fh.write(src)
            subprocess.run([cc[0], *flags, c_path, "-o", tmp_lib, "-lm"], capture_output=True, timeout=300,
                           check=True)
            os.replace(tmp_lib, lib_path)
        except (OSError, subprocess.SubprocessError):
            _FAILED.add(key)
            return None
        finally:
            for p in (c_path, tmp_lib):
                if os.path.exists(p):
                    os.unlink(p)
    try:
        fn = ctypes.CDLL(lib_path).certgen_grid
    except (OSError, AttributeError):
        _FAILED.add(key)
        return None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.POINTER(ctypes.c_double),
                   ctypes.POINTER(ctypes.c_long), ctypes.POINTER(ctypes.c_long)]
    fn.restype = ctypes.c_int
    LIBS[key] = fn
    return fn


def _threads() -> int:
    import os

    env = os.environ.get("CERTGEN_GRID_THREADS")
    if env and env.isdigit():
        return max(1, int(env))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(8, cores))


def _run_c(fn: Callable[..., int], pts: Array) -> tuple[float, int, int]:
    """(worst, index, nan count) over the rows of ``pts``; large blocks are split across threads.

    ctypes releases the GIL during the call, so plain threads run the kernel in parallel; parts are
    combined by (value, index), which gives the same answer as one serial pass.
    """
    import ctypes
    from concurrent.futures import ThreadPoolExecutor

    def part(block: Array, offset: int) -> tuple[float, int, int]:
        w, i, k = ctypes.c_double(), ctypes.c_long(), ctypes.c_long()
        fn(block.ctypes.data, block.shape[0], ctypes.byref(w), ctypes.byref(i), ctypes.byref(k))
        return w.value, (i.value + offset if i.value >= 0 else -1), k.value

    total = pts.shape[0]
    nthreads = _threads() if total >= C_SUPER_CHUNK // 4 else 1
    results: list[tuple[float, int, int]] = []
    pool = ThreadPoolExecutor(max_workers=nthreads) if nthreads > 1 else None
    try:
        for start in range(0, total, C_SUPER_CHUNK):
            block = np.ascontiguousarray(pts[start : start + C_SUPER_CHUNK], dtype=np.float64)
            if pool is None:
                results.append(part(block, start))
                continue
            step = -(-block.shape[0] // nthreads)
            futures = [pool.submit(part, block[s : s + step], start + s)
                       for s in range(0, block.shape[0], step)]
            results += [f.result() for f in futures]
    finally:
        if pool is not None:
            pool.shutdown()
    return _combine(results)


def _combine(parts: Sequence[tuple[float, int, int]]) -> tuple[float, int, int]:
    nans = sum(p[2] for p in parts)
    found = [(w, i) for w, i, _ in parts if i >= 0]
    if not found:
        return float("nan"), -1, nans
    w, i = min(found)
    return w, i, nans


def _run_numpy(prog: Program, pts: Array) -> tuple[float, int, int]:
    """Replay ``prog`` with numpy ufuncs, one chunk at a time (intermediates bounded by NUMPY_BUDGET)."""
    ops = _np_ops()
    chunk = int(max(256, min(1 << 16, NUMPY_BUDGET // (8 * prog.nslots))))
    parts: list[tuple[float, int, int]] = []
    with np.errstate(all="ignore"):
        for start in range(0, pts.shape[0], chunk):
            # coordinate-major copy: every ufunc below then streams contiguous memory
            block = np.ascontiguousarray(pts[start : start + chunk].T, dtype=np.float64)
            slots: list[object] = [np.float64(0.0)] * prog.nslots
            for name, out, i0, i1, value in prog.ops:
                if name == "CONST":
                    slots[out] = np.float64(value)
                elif name == "INPUT":
                    slots[out] = block[i0]
                elif i1 >= 0:
                    slots[out] = ops[name](slots[i0], slots[i1])
                else:
                    slots[out] = ops[name](slots[i0])
            vals = np.broadcast_to(np.asarray(slots[prog.result], dtype=np.float64), (block.shape[1],))
            parts.append(_reduce(vals, start))
    return _combine(parts)


def _reduce(vals: Array, offset: int) -> tuple[float, int, int]:
    nan = np.isnan(vals)
    k = int(nan.sum())
    if k == vals.shape[0]:
        return float("nan"), -1, k
    i = int(np.argmin(np.where(nan, np.inf, vals))) if k else int(np.argmin(vals))
    if k and np.isinf(vals[i]) and vals[i] > 0:  # argmin of an all-(+inf or nan) block may land on a nan
        i = int(np.flatnonzero(~nan)[0])
    return float(vals[i]), offset + i, k


def _run_casadi(f: Any, pts: Array) -> tuple[float, int, int]:
    """casadi's own virtual machine over fixed-size chunks (``Function.map``): the reference engine."""
    total = pts.shape[0]
    chunk = min(CHUNK, total)
    fm = f.map(chunk, "serial")
    parts: list[tuple[float, int, int]] = []
    for start in range(0, total, chunk):
        block = pts[start : start + chunk]
        k = block.shape[0]
        if k < chunk:
            block = np.concatenate([block, np.repeat(block[-1:], chunk - k, axis=0)], axis=0)
        vals = np.asarray(fm(block.T), dtype=np.float64).ravel()[:k]
        parts.append(_reduce(vals, start))
    return _combine(parts)


def grid_evaluate(margin: Callable[[Any], Any], dim: int, pts: Array,
                  engine: str = "auto") -> GridResult:
    """Worst value of ``margin(w) / |w|^2`` over the rows of ``pts``, and the point that attains it.

    Parameters
    ----------
    margin:
        Builds a scalar casadi SX expression from the symbolic vector ``w`` (size ``dim``).
    dim:
        Number of coordinates of a point; ``pts`` has shape ``(N, dim)``.
    pts:
        The sample points, one per row.
    engine:
        ``auto`` (default), or one of :data:`GRID_ENGINES` to insist on it (``ValueError`` when it
        cannot run). ``auto`` uses a cached compiled kernel when one exists, compiles one when the work
        (points x instructions) exceeds :data:`C_MIN_WORK` and gcc is available, else replays the graph
        with numpy; a graph with an operation outside the translated set runs on casadi.

    Returns
    -------
    GridResult
        The worst margin, its witness, the engine that ran and its rate.

    Notes
    -----
    All engines evaluate the same casadi graph operation by operation in IEEE double precision
    (the C kernel is compiled without fast-math or FMA contraction), so they agree to rounding of
    the elementary functions; memory beyond ``pts`` is bounded by the chunk size of each engine.
    """
    import time

    import casadi as ca

    if engine not in ("auto", *GRID_ENGINES):
        raise ValueError(f"unknown grid engine {engine!r}; expected auto or one of {GRID_ENGINES}")
    if pts.ndim != 2 or pts.shape[1] != dim:
        raise ValueError(f"pts has shape {pts.shape}; expected (N, {dim})")
    t0 = time.perf_counter()
    w = ca.SX.sym("w", dim)
    expr = margin(w) / (ca.sumsqr(w) + 1e-300)
    f = ca.Function("margin", [w], [expr])
    total = pts.shape[0]
    if total == 0:
        return GridResult(float("inf"), np.zeros(dim), 0, engine if engine != "auto" else "none", 0.0, 0)
    prog = translate(f, dim) if engine != "casadi" else None
    if engine in ("c", "numpy") and prog is None:
        raise ValueError(f"grid engine {engine!r}: the margin uses an operation outside the translated set")
    ran = "casadi"
    kernel = None
    if prog is not None and engine in ("auto", "c"):
        big = engine == "c" or total * len(prog.ops) >= C_MIN_WORK
        kernel = _c_kernel(prog, compile_ok=big)
        if kernel is None and engine == "c":
            raise ValueError("grid engine 'c': no working gcc, or the kernel failed to compile")
    if kernel is not None:
        worst, arg, nans = _run_c(kernel, pts)
        ran = "c"
    elif prog is not None:
        worst, arg, nans = _run_numpy(prog, pts)
        ran = "numpy"
    else:
        worst, arg, nans = _run_casadi(f, pts)
    elapsed = max(time.perf_counter() - t0, 1e-12)
    witness = np.array(pts[arg if arg >= 0 else 0], dtype=np.float64)
    return GridResult(worst, witness, total, ran, total / elapsed, nans)


def grid_check(
    name: str,
    mode: str | None,
    margin: Callable[[Any], Any],
    coords: Sequence[str],
    pts: Array,
    detail: str = "",
) -> Check:
    """A grid check with its worst margin and, on failure, the witness (named coordinates)."""
    res = grid_evaluate(margin, len(coords), pts)
    failed = res.worst < -TOL or res.nan_count > 0  # a NaN margin is no evidence of the inequality
    witness = {c: float(v) for c, v in zip(coords, res.witness, strict=True)} if failed else None
    # the rate is timing, not data: it stays out of the JSON (determinism) and goes to the report footer
    info = f"engine {res.engine}" + (f", {res.nan_count} NaN margins" if res.nan_count else "")
    return Check(name=name, mode=mode, method="grid", status="failed" if failed else "passed",
                 worst_margin=res.worst, points=res.points, witness=witness,
                 detail=f"{detail}; {info}" if detail else info, rate=res.rate)


def psd_check(name: str, mode: str | None, M: Array, detail: str = "", scale: float | None = None) -> Check:
    """``M >= 0`` by its smallest eigenvalue (relative to ``scale``, default ||M||)."""
    with np.errstate(over="ignore", invalid="ignore"):
        M = 0.5 * (M + M.T)
    if not np.all(np.isfinite(M)):
        return Check(name=name, mode=mode, method="lmi", status="failed", worst_margin=None, points=0, witness=None,
                     detail="the matrix overflows in floating point (badly scaled data)")
    lam = float(np.linalg.eigvalsh(M).min())
    s = scale if scale is not None else max(float(np.linalg.norm(M, 2)), 1e-300)
    ok = lam >= -TOL * s
    return Check(name=name, mode=mode, method="lmi", status="passed" if ok else "failed",
                 worst_margin=lam, points=0, witness=None, detail=detail)


def pd_check(name: str, mode: str | None, M: Array, detail: str = "") -> Check:
    """``M > 0`` by its smallest eigenvalue."""
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    return Check(name=name, mode=mode, method="lmi", status="passed" if lam > 0 else "failed",
                 worst_margin=lam, points=0, witness=None, detail=detail)


def quad(M: Array, v: Any) -> Any:
    """v' M v for a casadi column vector v."""
    import casadi as ca

    return ca.dot(v, ca.mtimes(ca.DM(M), v))


def mat(M: Array, v: Any) -> Any:
    import casadi as ca

    return ca.mtimes(ca.DM(M), v)
