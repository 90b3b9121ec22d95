"""``certgen sweep``: the certificate over a grid of parameter values, one ordinary analysis per point.

Each point is the spec with its named parameters set to the point's values (certgen.spec.parameters) and
analysed like ``certgen analyze`` would: its certificate holds for those values only. The sweep maps where a
family certifies and what it costs (bound, rate, ISS gain); it does not certify the family as a whole.

Every point is content-addressed: its key is the sha256 of the spec file's bytes, the point's values, the
analysis options and the fingerprint of the result cache (certgen's version and files, the numerical libraries'
versions: :func:`certgen.pipeline.result_cache.fingerprint`), and its certificate is stored under
``cache/<key>.json`` (written atomically, as soon as the point is done). A killed sweep loses only the points
that were running; a re-run reads the others back. A stored certified point is used only when it re-verifies
without a solver (:func:`certgen.pipeline.result_cache.reverify`, in the sweep's workers); otherwise it is computed
again, so a stale or edited file in the folder cannot show a point as certified that is not.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from itertools import product
from pathlib import Path
from typing import Any

from certgen.errors import ExitCode, SpecError
from certgen.pipeline.executor import CRASHED, map_ordered

#: at most this many points per sweep (a 31 x 31 map is 961)
MAX_POINTS = 10_000
DEFAULT_STEPS = 11


@dataclass(frozen=True)
class Axis:
    """One swept parameter and its values."""

    name: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class Row:
    """One point of the sweep: the parameter values and what the analysis found there."""

    values: tuple[float, ...]
    outcome: str  # certified | not-certified | bad-input | failure | crashed
    tau_a_bound: float | None
    rate: float | None
    chi_bar: float | None
    gain: float | None  # the largest ISS gain gamma_p over the modes (cascades), else None
    detail: str
    cached: bool


@dataclass(frozen=True)
class Sweep:
    """A finished sweep: axes, rows in grid order (the last axis fastest), the exit code it implies."""

    spec_name: str
    axes: tuple[Axis, ...]
    rows: tuple[Row, ...]
    units: tuple[tuple[str, str], ...] = ()  # (parameter, unit) of the swept parameters that declare one
    box: tuple[tuple[str, float, float], ...] = ()  # the declared ranges of the swept parameters
    time_unit: str | None = None

    @property
    def code(self) -> ExitCode:
        """0 every point certified, 1 some point not certified, 2 bad input at a point, 3 a failure or a crashed
        worker (the worst)."""
        codes = {"certified": ExitCode.OK, "not-certified": ExitCode.NOT_CERTIFIED, "bad-input": ExitCode.SPEC,
                 "failure": ExitCode.FAILURE, "crashed": ExitCode.FAILURE}
        return max((codes[r.outcome] for r in self.rows), key=lambda c: c.severity, default=ExitCode.OK)


def parse_axis(text: str) -> Axis:
    """``name=lo:hi:n`` (n equally spaced values, ends included) or ``name=v1,v2,...``.

    Raises
    ------
    SpecError
        With path ``--param`` and what was expected.
    """
    m = re.match(r"^([A-Za-z][A-Za-z0-9]{0,31})=(.+)$", text.strip())
    if m is None:
        raise SpecError("--param", f"expected name=lo:hi:n or name=v1,v2,..., got {text!r}")
    name, body = m.group(1), m.group(2)
    try:
        if ":" in body:
            lo_s, hi_s, n_s = body.split(":")
            lo, hi, n = float(lo_s), float(hi_s), int(n_s)
            if n < 1 or not (math.isfinite(lo) and math.isfinite(hi)) or (n > 1 and not lo < hi):
                raise ValueError
            vals = grid(lo, hi, n)
        else:
            vals = tuple(float(v) for v in body.split(","))
            if not all(math.isfinite(v) for v in vals):
                raise ValueError
    except ValueError:
        raise SpecError("--param", f"{name}: expected lo:hi:n with lo < hi and n >= 1, or finite values v1,v2,...; "
                        f"got {body!r}") from None
    return Axis(name, vals)


def default_axes(spec_data: dict[str, Any]) -> tuple[Axis, ...]:
    """Without ``--param``: each declared range with DEFAULT_STEPS points, when one or two parameters have one."""
    from certgen.spec.parameters import parameter_ranges

    ranges = parameter_ranges(spec_data)
    if not 1 <= len(ranges) <= 2:
        declared = ", ".join(sorted(ranges)) or "none"
        raise SpecError("--param", f"give the parameters to sweep (--param name=lo:hi:n); parameters with a range: "
                        f"{declared} (a default grid needs one or two)")
    return tuple(Axis(n, grid(lo, hi, DEFAULT_STEPS)) for n, (lo, hi) in ranges.items())


def grid(lo: float, hi: float, n: int) -> tuple[float, ...]:
    """n equally spaced values from lo to hi, both ends exactly as given; the interior points at 15 significant
    digits, so that 0.8 + 0.4 * 15/16 is 1.175 in the table and the cache, not 1.1749999999999998 (the point moves by
    less than 1e-15 relative)."""
    if n == 1:
        return (lo,)
    inner = tuple(float(f"{lo + (hi - lo) * i / (n - 1):.15g}") for i in range(1, n - 1))
    return (lo, *inner, hi)


@cache
def _versions() -> tuple[tuple[str, str], ...]:
    from importlib.metadata import version

    import certgen

    return (("certgen", certgen.__version__), ("cvxpy", version("cvxpy")), ("clarabel", version("clarabel")))


def point_key(spec_sha: str, names: Sequence[str], values: Sequence[float], points: int, compare: bool,
              file: str = "") -> str:
    """The content address of one point (see the module docstring); ``file`` is the spec's path as given, which its
    certificate records (a stored point is checked against it)."""
    from certgen.pipeline.result_cache import fingerprint

    doc = {"spec": spec_sha, "point": [[n, repr(float(v))] for n, v in zip(names, values, strict=True)],
           "points": points, "compare": compare, "file": file,
           "build": fingerprint() or dict(_versions())}  # certgen's files and the libraries; versions without files
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _row_of(values: tuple[float, ...], cert_json: str | None, outcome: str, detail: str, cached: bool) -> Row:
    if cert_json is None:
        return Row(values, outcome, None, None, None, None, detail, cached)
    d = json.loads(cert_json)
    gains = [m.get("gamma_p") for m in d.get("modes", []) if m.get("gamma_p") is not None]
    reasons = d.get("reasons") or []
    return Row(values, d["verdict"], d.get("tau_a_bound"), d.get("a"), d.get("chi_bar"),
               max(gains) if gains else None, reasons[0] if reasons else detail, cached)


def _stored_ok(file: str, raw: bytes, point: dict[str, float], text: str) -> bool:
    """Whether a stored point may stand for its analysis: a certificate of the schema, of this spec file and its modes,
    at the point's values (:func:`certgen.pipeline.result_cache.belongs`); and, when certified, one that re-verifies
    (:func:`certgen.pipeline.result_cache.reverify`). A stored refusal is used as it is (it claims nothing; the worst a
    planted one does is hide a certificate)."""
    from certgen.certificate import Certificate
    from certgen.model.core import build_model
    from certgen.pipeline.result_cache import belongs, reverify
    from certgen.spec.load import spec_bytes_at

    try:
        loaded = spec_bytes_at(raw, file, point)
        cert = Certificate.model_validate_json(text)
        model = build_model(loaded.spec)
        if any((cert.parameters or {}).get(n) != v for n, v in point.items()):
            return False
        if cert.verdict == "certified":
            return reverify(cert, loaded, model) is not None
        return belongs(cert, loaded, model)
    except Exception:  # noqa: BLE001 - an entry that cannot be checked is computed again
        return False


def _analyze_point(args: tuple[str, bytes, tuple[str, ...], tuple[float, ...], int, bool, str | None]
                   ) -> tuple[str, str | None, str, bool]:
    """One point, in a worker process: (outcome, certificate JSON or None, message, whether it is the stored one).
    The spec comes as its file name and bytes; the point's LoadedSpec has the file's name and sha256, as load_spec_at
    gives. A stored certificate (the last item of ``args``) is checked here first (:func:`_stored_ok`), so that a
    resumed sweep checks and computes its points in one pass of the workers."""
    from certgen.errors import NumericalError
    from certgen.pipeline.api import run_analysis
    from certgen.pipeline.options import Options
    from certgen.spec.load import spec_bytes_at

    file, raw, names, values, points, compare, stored = args
    if stored is not None and _stored_ok(file, raw, dict(zip(names, values, strict=True)), stored):
        return json.loads(stored)["verdict"], stored, "", True
    try:
        loaded = spec_bytes_at(raw, file, dict(zip(names, values, strict=True)))
        cert = run_analysis(loaded, Options(points=points, compare=compare)).certificate
    except SpecError as exc:
        return "bad-input", None, exc.render(), False
    except (NumericalError, ArithmeticError, ValueError, RuntimeError) as exc:
        return "failure", None, f"{type(exc).__name__}: {exc}", False
    return cert.verdict, cert.to_json(), "", False


def _store(path: Path, text: str) -> None:
    from certgen.numeric.cachedir import write_atomically

    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(str(path), text.encode("utf-8"))


def run_sweep(spec: str | Path, axes: Sequence[Axis] | None = None, cache: Path | None = None, points: int = 2000,
              compare: bool = False, jobs: int = 1, progress: Callable[[int, int], None] | None = None,
              scheduler: str | None = None) -> Sweep:
    """Analyse ``spec`` at every point of the grid ``axes`` (default: :func:`default_axes`).

    Parameters
    ----------
    spec : path
        A spec with a ``parameters`` block naming every swept parameter.
    axes : sequence of Axis, optional
        One or more axes; the grid is their product, the last axis varying fastest.
    cache : Path, optional
        Folder of the content-addressed certificates (no cache without one).
    points, compare :
        As for ``certgen analyze`` (``compare`` off by default: the sweep reads verdicts and bounds).
    jobs : int
        Worker processes (1: in this process).
    progress : callable, optional
        Called with (points done, points in all) after each point.
    scheduler : str, optional
        ``"local"`` (a Dask LocalCluster of ``jobs`` workers) or ``"tcp://HOST:PORT"``
        (certgen.pipeline.executor); a point whose worker keeps dying is recorded as ``crashed`` and the sweep
        goes on (a re-run computes it again: it is not cached).

    Raises
    ------
    SpecError
        For a spec that does not load, an axis naming no declared parameter, or a grid above MAX_POINTS.
    """
    from certgen.spec.load import load_spec

    # the spec itself must load (at its own values) before any point runs; its box is not needed here (and a
    # family that cannot be certified as a box, with a ranged jump map, can still be swept)
    base = load_spec(spec, with_family=False)
    declared = set(base.yaml.data.get("parameters") or {})
    axes = tuple(axes) if axes else default_axes(base.yaml.data)
    for ax in axes:
        if ax.name not in declared:
            raise SpecError("--param", f"{ax.name!r} is not a parameter of {base.file}; declared: "
                            f"{', '.join(sorted(declared)) or 'none'}", base.file)
    if len({ax.name for ax in axes}) != len(axes):
        raise SpecError("--param", "a parameter is swept twice", base.file)
    grid = list(product(*(ax.values for ax in axes)))
    if len(grid) > MAX_POINTS:
        raise SpecError("--param", f"{len(grid)} points; at most {MAX_POINTS} allowed", base.file)
    names = tuple(ax.name for ax in axes)
    keys = [point_key(base.sha256, names, vals, points, compare, base.file) for vals in grid]
    results: dict[int, Row] = {}
    stored: list[str | None] = []
    for key in keys:
        path = cache / f"{key}.json" if cache is not None else None
        try:
            stored.append(path.read_text(encoding="utf-8") if path is not None and path.is_file() else None)
        except (OSError, ValueError):
            stored.append(None)  # an unreadable entry is recomputed (and overwritten)
    if progress is not None:
        progress(0, len(grid))
    # the spec's bytes travel with each task, so that a worker on another machine needs no shared file system
    raw = Path(spec).read_bytes()
    tasks = [(str(spec), raw, names, tuple(vals), points, compare, text)
             for vals, text in zip(grid, stored, strict=True)]
    outcomes: Iterator[tuple[str, str | None, str, bool]] = map_ordered(
        _analyze_point, tasks, jobs, scheduler, crashed=lambda _t, msg: (CRASHED, None, msg, False))
    for i, (outcome, cert_json, message, kept) in enumerate(outcomes):
        if cert_json is not None and cache is not None and not kept:
            _store(cache / f"{keys[i]}.json", cert_json)
        results[i] = _row_of(tuple(grid[i]), cert_json, outcome, message, kept)
        if progress is not None:
            progress(i + 1, len(grid))
    block = base.yaml.data.get("parameters") or {}
    units = tuple((n, str(block[n]["unit"])) for n in names if isinstance(block.get(n), dict) and block[n].get("unit"))
    box = tuple((n, float(block[n]["range"][0]), float(block[n]["range"][1])) for n in names
                if isinstance(block.get(n), dict) and block[n].get("range"))
    time_unit = base.spec.units.time if base.spec.units is not None else None
    return Sweep(base.spec.name, axes, tuple(results[i] for i in range(len(grid))), units, box, time_unit)


COLUMNS = ("outcome", "tau_a_bound", "rate", "chi_bar", "gain", "cached", "detail")


def _cell(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_csv(sweep: Sweep, path: Path, with_cached: bool = False) -> Path:
    """The table: one row per point in grid order, floats as repr (round-trip). The ``cached`` column is left
    out unless asked for, so that a resumed sweep writes the same bytes as an uninterrupted one."""
    import csv

    cols = [c for c in COLUMNS if with_cached or c != "cached"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([*(ax.name for ax in sweep.axes), *cols])
        for r in sweep.rows:
            w.writerow([*(repr(v) for v in r.values), *(_cell(getattr(r, c)) for c in cols)])
    return path


def write_parquet(sweep: Sweep, path: Path) -> Path | None:
    """The same table as Parquet when pyarrow is installed (None otherwise)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    cols: dict[str, list[object]] = {ax.name: [r.values[k] for r in sweep.rows] for k, ax in enumerate(sweep.axes)}
    for c in COLUMNS:
        if c != "cached":
            cols[c] = [getattr(r, c) for r in sweep.rows]
    pq.write_table(pa.table(cols), path)
    return path


__all__ = ["Axis", "Row", "Sweep", "default_axes", "parse_axis", "point_key", "run_sweep", "write_csv",
           "write_parquet"]
