"""certgen benchmarks: every figure against its floor, measured in the same run (``make bench``).

Rows (median over repeats, with min and max):

* start-up: ``certgen --help`` and ``certgen schema`` against ``python -c pass``; ``certgen analyze``
  of the demo spec (specs/zhang_tanwani_2019.yaml) against ``python -c "import cvxpy, sympy, casadi"`` (subprocess wall
  time, so interpreter start and imports count).
* LMI stage: ``certgen.design.lyapunov.solve_lyapunov(., "max-decay")`` for every mode's F and A of a random
  cascade (benchmarks/generate.py) against Clarabel's own ``solve_time`` for the very same SDPs
  (recorded by wrapping ``certgen.design.lyapunov._solve``); the fixed-Q path (``lyapunov``) against
  ``scipy.linalg.solve_continuous_lyapunov`` on the same matrices.
* speed (issue #16): the default and ``--no-compare`` analyze of the demo (median of 5) against the import
  floor, ``validate specs/`` and a 25-point ``sweep`` with ``--jobs 2`` against ``--jobs 1``, and the paper's
  ``simulate`` over 30 s.
* grid checks: points per second of ``certgen.check.cascade.grid_evaluate`` against a chunked plain-numpy
  evaluation of the same inequality, for the V_p decrease inequality of a mode and the paper's
  nonlinear mode 2 (x1' = x2 + 0.25|x1|, x2' = sat(x1) + u, u = -sat(x1) - 2 x1 - 2 x2).

The table goes to the terminal and to benchmarks/latest.md. ``--quick`` skips n = 50 and uses fewer
repeats (for development; the README figures come from a full run).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.generate import cascade_spec, write_spec  # noqa: E402

PY = sys.executable
CERTGEN = str(Path(sys.executable).parent / "certgen")
DEMO = "specs/zhang_tanwani_2019.yaml"  # what `make demo` analyses
GRID_SPEC = "specs/cascade_two_mode.yaml"  # a cascade whose V_p decrease inequality the grid case times
GRID_POINTS = 2_000_000
PEAK_POINTS = 10_000_000
NUMPY_CHUNK = 65_536


@dataclass(frozen=True)
class Stat:
    """Median, min and max of repeated measurements (seconds, or points per second)."""

    median: float
    lo: float
    hi: float
    n: int

    @staticmethod
    def of(xs: list[float]) -> Stat:
        return Stat(statistics.median(xs), min(xs), max(xs), len(xs))


@dataclass(frozen=True)
class Row:
    group: str
    case: str
    certgen: Stat
    floor_name: str
    floor: Stat
    unit: str  # "s" (lower is better) or "pts/s" (higher is better)
    note: str = ""

    @property
    def ratio(self) -> float:
        return self.certgen.median / self.floor.median if self.floor.median > 0 else float("nan")


def fmt(x: float, unit: str) -> str:
    if unit == "pts/s":
        return f"{x / 1e6:.3g} M/s"
    if x >= 1:
        return f"{x:.3g} s"
    if x >= 1e-3:
        return f"{x * 1e3:.3g} ms"
    return f"{x * 1e6:.3g} µs"


def fmt_stat(s: Stat, unit: str) -> str:
    if s.n == 1:
        return f"{fmt(s.median, unit)} (1 run)"
    return f"{fmt(s.median, unit)} ({fmt(s.lo, unit)} – {fmt(s.hi, unit)}, n={s.n})"


T0 = time.perf_counter()


def progress(what: str) -> None:
    print(f"[{time.perf_counter() - T0:6.1f} s] {what}", file=sys.stderr, flush=True)


#: the whole run must finish in five minutes: repeats beyond the first stop when this is spent
BUDGET = 240.0


def repeat(fn: Callable[[], float], n: int, case_budget: float = 30.0) -> Stat:
    """Up to ``n`` runs of ``fn`` (which returns its own measurement); at least one, more while the
    case's and the run's time budgets allow another run of the same length."""
    xs: list[float] = []
    start = time.perf_counter()
    while len(xs) < n:
        t = time.perf_counter()
        xs.append(fn())
        last = time.perf_counter() - t
        spent = time.perf_counter() - start
        if spent + last > case_budget or time.perf_counter() - T0 + last > BUDGET:
            break
    return Stat.of(xs)


def wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t


# ---------------------------------------------------------------------------------------- start-up


def startup_rows(reps: int) -> list[Row]:
    ok = subprocess.run([CERTGEN, "analyze", DEMO], cwd=ROOT, capture_output=True, check=False).returncode
    progress("start-up")
    rows = []
    bare = repeat(lambda: wall([PY, "-c", "pass"]), reps)
    for args in (["--help"], ["schema"]):
        ours = repeat(lambda a=args: wall([CERTGEN, *a]), reps)
        rows.append(Row("start-up", "certgen " + " ".join(args), ours, "python -c pass", bare, "s"))
    imports = repeat(lambda: wall([PY, "-c", "import cvxpy, sympy, casadi"]), max(3, reps // 2))
    rows.append(Row("start-up", f"certgen analyze {Path(DEMO).name}",
                    repeat(lambda: wall([CERTGEN, "analyze", DEMO]), max(3, reps // 2)),
                    "import cvxpy, sympy, casadi", imports, "s", f"exit {ok}, 20k points per grid check"))
    # the certificate alone: no side-by-side searches, no periodic lower bound (what validate runs)
    rows.append(Row("start-up", f"certgen analyze --no-compare {Path(DEMO).name}",
                    repeat(lambda: wall([CERTGEN, "analyze", "--no-compare", DEMO]), max(3, reps // 2)),
                    "import cvxpy, sympy, casadi", imports, "s", "20k points per grid check"))
    return rows


# ------------------------------------------------------------------------------- speed (issue #16)

FAMILY = "specs/msd_family.yaml"


def speed_rows(reps: int) -> list[Row]:
    """The issue-16 rows, each median of ``reps`` whole-process runs (outside the start-up rows' budget, which
    would cut a 25 s command to one run): the default and --no-compare analyze of the demo against the import
    floor, validate of specs/ with two jobs against one, the issue-18 961-point (31 x 31) sweep with two jobs
    against one (fresh caches, so every point is computed; one run each, about 5 and 9 minutes), and the paper's
    simulate over 30 s."""
    progress("speed rows")

    def med(cmd: list[str], n: int = reps) -> Stat:
        return Stat.of([wall(cmd) for _ in range(n)])

    def sweep(jobs: int) -> float:
        with tempfile.TemporaryDirectory(prefix="certgen-sweep-") as d:
            return wall([CERTGEN, "sweep", FAMILY, "--param", "k=1:4:31", "--param", "c=0:3:31",
                         "--jobs", str(jobs), "-o", d])

    imports = med([PY, "-c", "import cvxpy, sympy, casadi, numpy, scipy.linalg"])
    floor = "import cvxpy, sympy, casadi, numpy, scipy.linalg"
    rows = [
        Row("speed", f"certgen analyze {Path(DEMO).name} (default)", med([CERTGEN, "analyze", DEMO]), floor,
            imports, "s", "with the comparisons, the fixed-rate rule search and the periodic baseline"),
        Row("speed", f"certgen analyze --no-compare {Path(DEMO).name}",
            med([CERTGEN, "analyze", "--no-compare", DEMO]), floor, imports, "s", "the certificate alone"),
        Row("speed", "certgen validate specs/ --jobs 2", med([CERTGEN, "validate", "specs/", "--jobs", "2"]),
            "the same with --jobs 1", med([CERTGEN, "validate", "specs/", "--jobs", "1"]), "s",
            "target <= 0.6x; same output bytes (tests/test_validate.py)"),
        Row("speed", "certgen sweep msd_family.yaml, 31 x 31 = 961 points, --jobs 2", Stat.of([sweep(2)]),
            "the same with --jobs 1", Stat.of([sweep(1)]), "s",
            "target <= 0.6x; fresh caches; same table bytes (tests/test_parameters.py)"),
        Row("speed", "certgen simulate zhang_tanwani_2019.yaml --objective max-decay --t-final 30 --x0 1,1",
            med([CERTGEN, "simulate", DEMO, "--objective", "max-decay", "--t-final", "30", "--x0", "1,1"]),
            floor, imports, "s", "analysis (no comparisons) and the 30 s simulation, without `-o` (no plots); "
            "tau_a = 1.01 x the D1-D3 bound, 85.6 s, so no switch within 30 s"),
    ]
    # a second run of an unchanged spec: the certificate from the result cache, re-verified without a solver (the rows
    # above run with CERTGEN_CACHE=0, as issue #16's rules ask: result caches cleared between runs)
    with env("CERTGEN_CACHE", None):
        wall([CERTGEN, "analyze", DEMO])
        wall([CERTGEN, "validate", "specs/"])
        rows += [
            Row("speed", f"certgen analyze {Path(DEMO).name} (default), warm result cache",
                med([CERTGEN, "analyze", DEMO]), floor, imports, "s",
                "the certificate of an unchanged spec from the result cache, re-verified without a solver"),
            Row("speed", "certgen validate specs/ --jobs 2, warm result cache",
                med([CERTGEN, "validate", "specs/", "--jobs", "2"]), floor, imports, "s",
                "every spec unchanged: each certificate from the cache, re-verified"),
        ]
    return rows


# ------------------------------------------------------------------------------------------- LMI


@contextlib.contextmanager
def clarabel_times() -> Iterator[list[float]]:
    """Record Clarabel's ``solve_time`` of every SDP certgen solves while the block runs."""
    from certgen.design import lyapunov as lmi

    times: list[float] = []
    orig = lmi.solve_sdp

    def recording(prob: object, what: str) -> None:
        orig(prob, what)
        times.append(float(prob.solver_stats.solve_time))  # type: ignore[attr-defined]

    lmi.solve_sdp = recording  # type: ignore[assignment]
    try:
        yield times
    finally:
        lmi.solve_sdp = orig  # type: ignore[assignment]


def fresh_lmi() -> None:
    """Forget certgen's in-process memos of the bound searches, so each repeat solves again (the per-block
    Lyapunov designs are not memoised)."""
    from certgen.design import min_bound, min_bound_sampled

    min_bound.DESIGN_MEMO.clear()
    min_bound_sampled.DESIGN_MEMO.clear()


def model_matrices(n: int, m: int, workdir: Path) -> list[np.ndarray]:
    """F and A of every mode of a generated spec, read back through certgen's loader.

    A spec above the loader's size limit (n = 50, m = 20 is ~3 MB) is validated in memory instead.
    """
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec, validate_data
    from certgen.spec.yamlload import MAX_BYTES

    seed = 1000 * n + m
    path = write_spec(workdir, n, m, seed)
    if path.stat().st_size <= MAX_BYTES:
        spec = load_spec(path).spec
    else:
        spec = validate_data(cascade_spec(n, m, seed), str(path))
    model = build_model(spec)
    return [M for mode in model.modes for M in (mode.F, mode.A)]


def max_decay_times(n: int, m: int, reps: int, workdir: Path) -> dict[str, list[float]]:
    """certgen's max-decay LMI stage for every mode's F and A, and Clarabel's time for the same SDPs."""
    from certgen.design.lyapunov import solve_lyapunov

    solve_lyapunov(np.array([[-1.0, 1.0], [0.0, -2.0]]), "max-decay")  # cvxpy's first-call set-up
    mats = model_matrices(n, m, workdir)
    raw: list[float] = []
    sdps: list[float] = []

    def ours_fn() -> float:
        fresh_lmi()
        with clarabel_times() as times:
            t = time.perf_counter()
            for M in mats:
                solve_lyapunov(M, "max-decay")
            elapsed = time.perf_counter() - t
        raw.append(sum(times))
        sdps.append(len(times))
        return elapsed

    ours = repeat(ours_fn, reps, case_budget=12.0)
    return {"ours": [ours.median, ours.lo, ours.hi, ours.n], "raw": raw, "sdps": sdps,
            "matrices": [len(mats)]}


def max_decay_row(n: int, m: int, reps: int, workdir: Path, data: dict[str, list[float]] | None = None,
                  note: str = "") -> Row:
    if data is None:
        progress(f"LMI max-decay n={n} m={m}")
        data = max_decay_times(n, m, reps, workdir)
    med, lo, hi, k = data["ours"]
    case = f"n={n}, m={m} ({int(data['matrices'][0])} matrices, {int(data['sdps'][0])} SDPs)"
    return Row("LMI max-decay", case, Stat(med, lo, hi, int(k)), "Clarabel", Stat.of(data["raw"]), "s", note)


def start_lmi_job(n: int, m: int, workdir: Path) -> subprocess.Popen[str]:
    """One max-decay case in a parallel process (n = 50 takes minutes: the second core runs it while
    this process measures everything else; its floor, Clarabel's time, is measured inside it)."""
    return subprocess.Popen([PY, str(Path(__file__).resolve()), "--lmi-job", str(n), str(m), str(workdir)],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)


def finish_lmi_job(job: subprocess.Popen[str], n: int, m: int) -> Row:
    progress(f"waiting for the LMI n={n} m={m} process")
    out, _ = job.communicate()
    if job.returncode != 0:
        raise RuntimeError(f"LMI job n={n} m={m} failed with exit code {job.returncode}")
    data = json.loads(out.strip().splitlines()[-1])
    return max_decay_row(n, m, 1, Path(), data, "ran in a parallel process, beside the other rows")


def lmi_rows(sizes: list[tuple[int, int, int]], lyap_sizes: list[tuple[int, int]],
             workdir: Path) -> list[Row]:
    from scipy.linalg import solve_continuous_lyapunov

    from certgen.design.lyapunov import solve_lyapunov

    rows = [max_decay_row(n, m, reps, workdir) for n, m, reps in sizes]
    for n, m in lyap_sizes:
        progress(f"LMI lyapunov n={n} m={m}")
        mats = model_matrices(n, m, workdir)
        eye = np.eye(n)

        def ours_fn(mats: list[np.ndarray] = mats) -> float:
            fresh_lmi()
            t = time.perf_counter()
            for M in mats:
                solve_lyapunov(M, "lyapunov")
            return time.perf_counter() - t

        def floor_fn(mats: list[np.ndarray] = mats, eye: np.ndarray = eye) -> float:
            t = time.perf_counter()
            for M in mats:
                solve_continuous_lyapunov(M.T, -eye)
            return time.perf_counter() - t

        rows.append(Row("LMI lyapunov (fixed Q)", f"n={n}, m={m}", repeat(ours_fn, 7),
                        "scipy", repeat(floor_fn, 7), "s"))
    return rows


# ------------------------------------------------------------------------------------------ grid


@dataclass(frozen=True)
class GridCase:
    name: str
    dim: int
    margin: Callable[[object], object]
    numpy_margin: Callable[[np.ndarray], np.ndarray]  # rows -> margins (before the |w|^2 division)
    note: str


def vp_case() -> GridCase:
    """The V_p decrease inequality of mode 0 of GRID_SPEC, with the constants the pipeline designs."""
    import casadi as ca

    from certgen.bounds.cascade import ModeGains
    from certgen.check.grid import mat, quad
    from certgen.model.core import build_model
    from certgen.pipeline.modes import design_modes
    from certgen.spec.load import load_spec

    loaded = load_spec(ROOT / GRID_SPEC)
    model = build_model(loaded.spec)
    g = design_modes(loaded, model, "max-decay", sampled=False).gains[0]
    assert isinstance(g, ModeGains)
    mode = model.modes[0]
    nc, no, nd = model.n_c, model.n_o, model.n_d
    A, B, F, G, Po, Pc = mode.A, mode.B, mode.F, mode.G, g.P_o, g.P_c

    def margin(v: object) -> object:  # as in certgen.check.cascade.cascade_checks (vp_margin)
        x, e, d = v[:nc], v[nc : nc + no], v[nc + no : nc + no + nd]  # type: ignore[index]
        xdot = mat(A, x) + mat(B, e)  # type: ignore[operator]
        edot = mat(F, e) + mat(G, d)  # type: ignore[operator]
        vp = g.weight * quad(Po, e) + quad(Pc, x)  # type: ignore[operator]
        vdot = 2 * g.weight * ca.dot(e, mat(Po, edot)) + 2 * ca.dot(x, mat(Pc, xdot))  # type: ignore[operator]
        return -g.a_p * vp + g.gamma_p * ca.sumsqr(d) - vdot  # type: ignore[operator]

    def numpy_margin(w: np.ndarray) -> np.ndarray:
        x, e, d = w[:, :nc], w[:, nc : nc + no], w[:, nc + no :]
        xdot = x @ A.T + e @ B.T
        edot = e @ F.T + d @ G.T
        vp = g.weight * np.einsum("ij,ij->i", e @ Po, e) + np.einsum("ij,ij->i", x @ Pc, x)
        vdot = 2 * g.weight * np.einsum("ij,ij->i", e @ Po, edot) + 2 * np.einsum("ij,ij->i", x @ Pc, xdot)
        return -g.a_p * vp + g.gamma_p * np.einsum("ij,ij->i", d, d) - vdot

    return GridCase("V_p decrease, mode 0 of cascade_two_mode", nc + no + nd, margin, numpy_margin,
                    f"dim {nc + no + nd}")


def paper_mode2_case() -> GridCase:
    """-V' of V = x'Px along the paper's nonlinear mode 2 (P from the linear part A'P + PA = -I)."""
    import casadi as ca
    from scipy.linalg import solve_continuous_lyapunov

    P = solve_continuous_lyapunov(np.array([[0.0, 1.0], [-2.0, -2.0]]).T, -np.eye(2))

    def sat(s: object) -> object:
        return ca.fmin(1, ca.fmax(-1, s))

    def margin(w: object) -> object:
        x1, x2 = w[0], w[1]  # type: ignore[index]
        u = -sat(x1) - 2 * x1 - 2 * x2  # type: ignore[operator]
        f = ca.vertcat(x2 + 0.25 * ca.fabs(x1), sat(x1) + u)
        return -2 * ca.dot(w, ca.mtimes(ca.DM(P), f))

    def numpy_margin(w: np.ndarray) -> np.ndarray:
        x1, x2 = w[:, 0], w[:, 1]
        s = np.minimum(1.0, np.maximum(-1.0, x1))
        u = -s - 2 * x1 - 2 * x2
        f1, f2 = x2 + 0.25 * np.abs(x1), s + u
        return -2 * (x1 * (P[0, 0] * f1 + P[0, 1] * f2) + x2 * (P[1, 0] * f1 + P[1, 1] * f2))

    return GridCase("paper mode 2 (abs, sat), -V'", 2, margin, numpy_margin, "dim 2")


def numpy_grid(case: GridCase, pts: np.ndarray) -> tuple[float, float]:
    """(rate, worst) of the plain-numpy chunked evaluation, with the same |w|^2 normalisation."""
    t = time.perf_counter()
    worst = np.inf
    for s in range(0, pts.shape[0], NUMPY_CHUNK):
        w = pts[s : s + NUMPY_CHUNK]
        v = case.numpy_margin(w) / (np.einsum("ij,ij->i", w, w) + 1e-300)
        worst = min(worst, float(v.min()))
    return pts.shape[0] / (time.perf_counter() - t), worst


@contextlib.contextmanager
def env(name: str, value: str | None) -> Iterator[None]:
    old = os.environ.get(name)
    if value is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def grid_rows(reps: int) -> list[Row]:
    from certgen.check.grid import grid_evaluate, sample_points

    rows = []
    for case in (vp_case(), paper_mode2_case()):
        progress(f"grid {case.name}")
        pts = sample_points(case.dim, GRID_POINTS, seed=0)
        np_runs = [numpy_grid(case, pts) for _ in range(reps)]
        floor = Stat.of([r for r, _ in np_runs])
        ref_worst = np_runs[0][1]
        variants: list[tuple[str, str, str | None, int]] = [
            ("auto", "auto", None, GRID_POINTS), ("c, 1 thread", "c", "1", GRID_POINTS),
            ("numpy replay", "numpy", None, GRID_POINTS), ("casadi VM (old engine)", "casadi", None, 200_000)]
        for label, engine, threads, npts in variants:
            sub = pts[:npts]
            with env("CERTGEN_GRID_THREADS", threads):
                first = grid_evaluate(case.margin, case.dim, sub, engine=engine)
                runs = [grid_evaluate(case.margin, case.dim, sub, engine=engine) for _ in range(reps)]
            agree = None
            if npts == GRID_POINTS:
                agree = abs(runs[0].worst - ref_worst) <= 1e-9 * max(abs(ref_worst), 1.0)
            note = f"engine {runs[0].engine}, {npts:.0e} points, first call {fmt(npts / first.rate, 's')}"
            if agree is not None:
                note += ", worst = numpy's" if agree else f", WORST DIFFERS ({runs[0].worst} vs {ref_worst})"
            rows.append(Row("grid", f"{case.name}: {label}", Stat.of([r.rate for r in runs]),
                            "numpy", floor, "pts/s", note))
    rows.append(peak_row())
    return rows


def peak_row() -> Row:
    """1e7 points of the paper's mode 2 through ``grid_evaluate`` in a fresh process: rate and peak RSS."""
    progress(f"grid peak memory, {PEAK_POINTS:.0e} points")
    out = subprocess.run([PY, str(Path(__file__).resolve()), "--peak"], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    data = json.loads(out.stdout.strip().splitlines()[-1])
    pts_mib = PEAK_POINTS * 2 * 8 / 2**20
    return Row("grid", f"paper mode 2, {PEAK_POINTS:.0e} points: auto", Stat.of([data["rate"]]),
               "numpy", Stat.of([data["numpy_rate"]]), "pts/s",
               f"engine {data['engine']}; peak RSS {data['peak_mib']:.0f} MiB "
               f"(points alone {pts_mib:.0f} MiB)")


def peak_main() -> None:
    from certgen.check.grid import grid_evaluate

    case = paper_mode2_case()
    pts = np.random.default_rng(0).standard_normal((PEAK_POINTS, 2))
    res = grid_evaluate(case.margin, case.dim, pts)
    numpy_rate, _ = numpy_grid(case, pts)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"rate": res.rate, "engine": res.engine, "peak_mib": peak, "numpy_rate": numpy_rate}))


# ------------------------------------------------------------------------------------------ report


def machine() -> str:
    cpu = "unknown"
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
        cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), cpu)
    from importlib.metadata import version

    from certgen.check import grid as check

    cc = check.compiler()
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    pkgs = ", ".join(f"{p} {version(p)}" for p in ("numpy", "scipy", "cvxpy", "clarabel", "casadi"))
    nproc = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (f"nproc {nproc}; CPU {cpu}; Python {platform.python_version()} ({platform.machine()}); {pkgs}; "
            f"gcc {cc[1] if cc else 'absent'}; load average {load}")


HEADERS = ("group", "case", "certgen", "floor", "ratio", "notes")
FLOORS = """Floors: start-up rows, a bare interpreter (`python -c pass`) or one that imports the heavy
stack (`python -c "import cvxpy, sympy, casadi"`); LMI max-decay, Clarabel's own `solve_time` summed
over the same SDPs certgen solved; LMI lyapunov, `scipy.linalg.solve_continuous_lyapunov` on the
same matrices; grid, plain numpy evaluating the same inequality in chunks of 65536 points. Ratio:
time rows certgen/floor (lower is better), rate rows certgen/floor (higher is better)."""


def cells(r: Row) -> tuple[str, ...]:
    ratio = f"{r.ratio:.3g}× " + ("rate" if r.unit == "pts/s" else "time")
    floor = f"{r.floor_name}: {fmt_stat(r.floor, r.unit)}"
    return (r.group, r.case, fmt_stat(r.certgen, r.unit), floor, ratio, r.note)


def markdown(rows: list[Row], info: str, elapsed: float) -> str:
    lines = ["# certgen benchmarks (`make bench`)", "", f"Machine: {info}", "",
             "Each figure: median (min – max, n = repeats); every floor was measured in the same run. "
             f"Whole run: {elapsed:.0f} s.", "", FLOORS.replace("\n", " "), "",
             "| " + " | ".join(HEADERS) + " |", "|" + " --- |" * len(HEADERS)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in cells(r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def show(rows: list[Row], info: str, elapsed: float) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a dependency; plain text otherwise
        print(markdown(rows, info, elapsed))
        return
    table = Table(title=f"certgen benchmarks — {info}",
                  caption=f"median (min – max, n = repeats); whole run {elapsed:.0f} s")
    for h in HEADERS:
        table.add_column(h, overflow="fold")
    for r in rows:
        table.add_row(*cells(r))
    console = Console(width=max(160, Console().width))
    console.print(table)
    console.print(FLOORS.replace("\n", " "))


def main() -> None:
    ap = argparse.ArgumentParser(description="certgen benchmarks")
    ap.add_argument("--quick", action="store_true", help="skip n = 50 and use fewer repeats")
    ap.add_argument("--peak", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--lmi-job", nargs=3, metavar=("N", "M", "DIR"), help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "latest.md")
    args = ap.parse_args()
    if args.peak:
        peak_main()
        return
    if args.lmi_job:
        n, m, d = args.lmi_job
        print(json.dumps(max_decay_times(int(n), int(m), 1, Path(d))))
        return
    t0 = time.perf_counter()
    os.environ["CERTGEN_CACHE"] = "0"  # every row computes its certificates, except the warm-cache rows
    lmi_reps = 1 if args.quick else 3
    sizes = [(n, m, lmi_reps) for n in (2, 10, 20) for m in (2, 10, 20)]
    lyap = [(n, m) for n in (2, 10, 20, 50) for m in (2, 10, 20)]
    with tempfile.TemporaryDirectory(prefix="certgen-bench-") as tmp:
        job = None if args.quick else start_lmi_job(50, 2, Path(tmp))
        rows = startup_rows(3 if args.quick else 7)
        rows += lmi_rows(sizes, lyap, Path(tmp))
        rows += grid_rows(3 if args.quick else 5)
        rows += speed_rows(1 if args.quick else 5)
        if job is not None:
            rows.insert(3 + len(sizes), finish_lmi_job(job, 50, 2))
    elapsed = time.perf_counter() - t0
    info = machine()
    show(rows, info, elapsed)
    args.out.write_text(markdown(rows, info, elapsed), encoding="utf-8")
    print(f"wrote {args.out.relative_to(ROOT) if args.out.is_relative_to(ROOT) else args.out}")


if __name__ == "__main__":
    main()
