"""Named parameters of a spec: ``parameters: {m: {value: 1.0, range: [0.8, 1.2], unit: kg}}``.

A matrix entry may be an expression of the parameters and ``pi`` instead of a number (``"-k/m"``). It is parsed
by the whitelist parser (certgen.spec.expr: no eval, only declared names and whitelisted functions) and
evaluated at the parameters' values before the spec is validated, so every later stage sees plain numbers and
the certificate is the certificate of those values (``parameters`` in its JSON). ``range`` declares a family:
the spec is then certified over the whole box (:func:`family`, ``parameter_box`` in the JSON,
docs/derivations.md §11; a sampled loop's plant A and B only); ``certgen sweep`` certifies its points one by one,
each at fixed values.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from certgen.errors import SpecError

#: parameter names: identifiers that cannot be mistaken for a state, input, output or disturbance coordinate
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9]{0,31}$")
_COORDINATE = re.compile(r"^(x|e|d|u|z|y|w|dy|dz)[0-9]+$")
MAX_PARAMETERS = 32


def parameter_values(data: Mapping[str, Any]) -> dict[str, float]:
    """The values of the ``parameters`` block (``{}`` without one), checked: names, finite values, ranges.

    Raises
    ------
    SpecError
        With the YAML path (``parameters.m.value``) and what was expected.
    """
    from certgen.spec.expr import FUNCTIONS

    block = data.get("parameters")
    if block is None:
        return {}
    if not isinstance(block, dict) or not block:
        raise SpecError("parameters", "expected a non-empty mapping name -> {value, range, unit}")
    if len(block) > MAX_PARAMETERS:
        raise SpecError("parameters", f"{len(block)} parameters; at most {MAX_PARAMETERS} allowed")
    values: dict[str, float] = {}
    for name, entry in block.items():
        path = f"parameters.{name}"
        if not isinstance(name, str) or not _NAME.match(name):
            raise SpecError(path, "a parameter name is a letter followed by letters or digits (at most 32)")
        if _COORDINATE.match(name) or name in FUNCTIONS or name == "pi":
            raise SpecError(path, f"{name!r} is reserved (a coordinate name, a function or pi); choose another")
        if not isinstance(entry, dict):
            raise SpecError(path, "expected a mapping with value (and optionally range, unit)")
        unknown = sorted(set(entry) - {"value", "range", "unit"})
        if unknown:
            raise SpecError(f"{path}.{unknown[0]}", "unknown key; expected value, range, unit")
        value = entry.get("value")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"{path}.value", f"expected a finite number, got {value!r}")
        rng = entry.get("range")
        if rng is not None:
            if (not isinstance(rng, list) or len(rng) != 2
                    or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                           for v in rng)):
                raise SpecError(f"{path}.range", f"expected [lo, hi] with finite numbers, got {rng!r}")
            if not rng[0] < rng[1]:
                raise SpecError(f"{path}.range", f"expected lo < hi, got {rng!r}")
            if not rng[0] <= value <= rng[1]:
                raise SpecError(f"{path}.value", f"value {value!r} lies outside its range {rng!r}")
        unit = entry.get("unit")
        if unit is not None and (not isinstance(unit, str) or not re.match(r"^[A-Za-z0-9/*^. -]{1,16}$", unit)):
            raise SpecError(f"{path}.unit", "expected a short unit name (letters, digits, / * ^ . - and spaces)")
        values[name] = float(value)
    return values


def parameter_ranges(data: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """The declared ranges (only the parameters that have one); :func:`parameter_values` checks them."""
    block = data.get("parameters") or {}
    return {n: (float(e["range"][0]), float(e["range"][1])) for n, e in block.items()
            if isinstance(e, dict) and e.get("range") is not None}


def with_values(data: Mapping[str, Any], values: Mapping[str, float]) -> dict[str, Any]:
    """A copy of the spec data with the parameters set to ``values`` and every range dropped: one point of the
    family (a sweep point, or the values a point's certificate records), analysed at fixed values."""
    import copy

    out = copy.deepcopy(dict(data))
    block = out.get("parameters")
    if not isinstance(block, dict):
        raise SpecError("parameters", "the spec declares no parameters to set")
    for name, v in values.items():
        if name not in block or not isinstance(block[name], dict):
            raise SpecError(f"parameters.{name}", f"no such parameter; declared: {', '.join(sorted(block))}")
        block[name]["value"] = float(v)
    for entry in block.values():
        if isinstance(entry, dict):
            entry.pop("range", None)
    return out


def substitute(data: Mapping[str, Any], values: Mapping[str, float]) -> dict[str, Any]:
    """The spec data with every string entry of a matrix (a list of lists) replaced by its value at ``values``.

    Expressions may use the parameters, ``pi`` and the whitelisted functions; anything else is a SpecError with
    the entry's YAML path (``modes[0].A[1][0]``). The ``parameters`` block stays (the schema records it).
    """
    memo: dict[str, Any] = {}

    def entry(text: str, path: str) -> float:
        # sympy only when a spec has an expression in a matrix (its import is most of a spec load otherwise)
        import sympy as sp

        from certgen.spec.expr import make_symbols, parse_expression

        if not memo:
            memo["symbols"] = make_symbols([*values, "pi"])
            # exact rationals, evaluated to 17 digits at the end: a 17-digit Float here would let a cancellation
            # below that precision change the function (a review's reproducer: 1e20 + 1 - m with m = 1e20)
            memo["subs"] = {memo["symbols"][n]: _rational(v) for n, v in values.items()}
            memo["subs"][memo["symbols"]["pi"]] = sp.pi
        symbols, subs = memo["symbols"], memo["subs"]
        expr = parse_expression(text, path, symbols)
        val = expr.subs(subs).evalf(17)
        if not val.is_real or not val.is_finite:
            raise SpecError(path, f"{text!r} is not a finite real number at {_shown(values)} (it is {val})")
        return float(val)

    def evaluate(path: str, rows: list[list[Any]]) -> list[list[Any]]:
        return [[entry(v, f"{path}[{i}][{j}]") if isinstance(v, str) else v for j, v in enumerate(row)]
                for i, row in enumerate(rows)]

    return map_matrices(data, evaluate)


def map_matrices(data: Mapping[str, Any], fn: Callable[[str, list[list[Any]]], list[list[Any]]]) -> dict[str, Any]:
    """A copy of the spec data with every matrix (a list of lists) that has a string entry replaced by
    ``fn(yaml_path, matrix)``; the top-level ``parameters`` block is left alone. The one walk both
    :func:`substitute` and :func:`family` use."""
    def walk(node: Any, path: str) -> Any:
        if isinstance(node, dict):
            return {k: (v if k == "parameters" and path == "" else walk(v, f"{path}.{k}" if path else str(k)))
                    for k, v in node.items()}
        if isinstance(node, list):
            if node and all(isinstance(r, list) for r in node):  # a matrix: its string entries are expressions
                return fn(path, node) if any(isinstance(v, str) for r in node for v in r) else node
            return [walk(v, f"{path}[{i}]") for i, v in enumerate(node)]
        return node

    out = walk(dict(data), "")
    assert isinstance(out, dict)
    return out


def _shown(values: Mapping[str, float]) -> str:
    return ", ".join(f"{n} = {v:g}" for n, v in values.items()) or "no parameters"


#: at most this many vertex matrices per matrix, and vertex combinations (A, B, F, G) per mode
MAX_VERTICES = 256
MAX_COMBINATIONS = 4096
#: parameter points at which the grid checks evaluate the true matrices (besides the nominal values)
SAMPLES = 16


@dataclass(frozen=True)
class Family:
    """A spec over a parameter box (docs/derivations.md §11).

    ``vertices[path]`` are matrices whose convex hull contains the matrix at ``path`` (``modes[0].A``, or a
    sampled loop's ``modes[0].plant.B``) for
    every parameter value in the box; ``samples`` are the matrices at ``sample_points`` (random points of the
    box, seeded), which the grid checks use; ``methods[path]`` says how the hull was obtained.
    """

    box: dict[str, tuple[float, float]]
    vertices: dict[str, tuple[list[list[float]], ...]]
    methods: dict[str, str]
    sample_points: tuple[dict[str, float], ...]
    samples: tuple[dict[str, list[list[float]]], ...]
    #: for the paths whose every ranged entry is multi-affine and free of pi: the vertex matrices as the exact
    #: rationals of the expressions at the box's corners (the spec's floats taken as the rationals they denote),
    #: in the order of ``vertices``; their hull contains the matrix for every value in the box exactly, which is
    #: what lets ``certgen verify`` prove a robust claim in rational arithmetic
    exact_vertices: dict[str, tuple[list[list[Fraction]], ...]] = field(default_factory=dict)


def family(data: Mapping[str, Any], values: Mapping[str, float]) -> Family | None:
    """The family of a spec whose parameters have ranges (None when none has one): a cascade mode's A, B, F, G or
    a sampled loop's plant A and B may depend on them.

    An entry that is multi-affine in the ranged parameters (affine in each separately: ``-k/m`` with m fixed,
    ``a*b``) takes its values at the box's vertices, and the matrix lies in the hull of the matrices at the
    vertices (a multi-affine map sends the box into the hull of its vertex images). Any other entry (``k/m``
    with m ranged, ``th**2``) is enclosed by interval arithmetic over the box (certgen.numeric.interval) and
    its interval's end points are combined with the vertices: a sound, coarser hull.

    Raises
    ------
    SpecError
        A ranged parameter in a jump map or a given matrix (for a sampled loop: anywhere but its plant's A and
        B), a non-integer power of a ranged parameter, an entry that cannot be enclosed or is unbounded over the
        box, or more vertices than MAX_VERTICES / MAX_COMBINATIONS.
    """
    import itertools

    import numpy as np
    import sympy as sp

    from certgen.numeric.interval import Interval, enclose
    from certgen.spec.expr import make_symbols, parse_expression

    box = parameter_ranges(data)
    if not box:
        return None
    sampled = data.get("kind") != "cascade"
    # the matrices that may depend on a ranged parameter: a cascade mode's four, a sampled loop's plant A and B
    # (its observer copies the plant, parameters included; L, K and C stay fixed: docs/derivations.md §11)
    allowed = re.compile(r"^modes\[[0-9]+\]\.plant\.[AB]$" if sampled else r"^modes\[[0-9]+\]\.[ABFG]$")
    symbols = make_symbols([*values, "pi"])
    # exact rationals for the fixed parameters and the corners, evaluated to 17 digits at the end (as substitute):
    # the multi-affine test, the enclosures and both vertex sets then describe one function
    fixed = {symbols[n]: _rational(v) for n, v in values.items() if n not in box}
    fixed[symbols["pi"]] = sp.pi
    ranged = [symbols[n] for n in box]
    out_v: dict[str, tuple[list[list[float]], ...]] = {}
    exact: dict[str, tuple[list[list[Fraction]], ...]] = {}
    methods: dict[str, str] = {}
    rng = np.random.default_rng(0)
    points = [{n: float(lo + (hi - lo) * rng.random()) for n, (lo, hi) in box.items()} for _ in range(SAMPLES)]
    exprs: dict[str, list[list[Any]]] = {}
    raw: dict[str, list[list[Any]]] = {}

    def parse(path: str, rows: list[list[Any]]) -> list[list[Any]]:
        raw[path] = [[parse_expression(v, f"{path}[{i}][{j}]", symbols) if isinstance(v, str) else _rational(v)
                      for j, v in enumerate(r)] for i, r in enumerate(rows)]
        exprs[path] = [[e.subs(fixed) if isinstance(v, str) else sp.Float(v, 17) for e, v in zip(er, r, strict=True)]
                       for er, r in zip(raw[path], rows, strict=True)]
        return rows

    map_matrices(data, parse)
    for path, mat in exprs.items():
        dep = {s for r in mat for e in r for s in e.free_symbols if s in ranged}
        if not dep:
            continue
        if not allowed.match(path):
            what = ("the output matrix C, the observer gain L, the controller gain K or a given matrix" if sampled
                    else "a jump map or a given matrix")
            raise SpecError(path, f"a ranged parameter here ({what}) is not supported over a range"
                            + ("; over a box only the plant's A and B may depend on the parameters" if sampled
                               else "") + "; write this matrix at fixed values, or sweep (certgen sweep)")
        affine: set[Any] = set()
        intervals: list[tuple[int, int, Interval]] = []
        for i, r in enumerate(mat):
            for j, e in enumerate(r):
                es = {s for s in e.free_symbols if s in ranged}
                if not es:
                    continue
                if e.is_polynomial(*es) and all(sp.degree(e, s) <= 1 for s in es):
                    affine |= es
                    continue
                if any(isinstance(q, sp.Pow) and not q.exp.is_integer for q in sp.preorder_traversal(e)):
                    # the enclosure would clip a square root's argument at 0: the matrix may not even be real
                    raise SpecError(f"{path}[{i}][{j}]", f"{e} has a non-integer power of a ranged parameter; over a "
                                    "range only polynomials, quotients and the whitelisted functions other than "
                                    "sqrt are enclosed: use a parameter for the root, or sweep the values")
                try:
                    iv = enclose(e, {s: Interval(box[s.name][0], box[s.name][1]) for s in es})
                except (ValueError, ArithmeticError) as exc:
                    raise SpecError(f"{path}[{i}][{j}]", f"{e} cannot be enclosed over the parameter box "
                                    f"({_shown_box(box)}): {exc}") from None
                if not iv.bounded:
                    raise SpecError(f"{path}[{i}][{j}]", f"{e} is unbounded over the parameter box "
                                    f"({_shown_box(box)}); narrow the range")
                intervals.append((i, j, iv))
        avars = sorted(affine, key=lambda s: s.name)
        count = 2 ** (len(avars) + len(intervals))
        if count > MAX_VERTICES:
            raise SpecError(path, f"{count} vertex matrices over the box (at most {MAX_VERTICES}); fewer ranged "
                            "parameters in this matrix")
        verts = []
        for corner in itertools.product(*[(box[s.name][0], box[s.name][1]) for s in avars]):
            at = dict(zip(avars, map(_rational, corner), strict=True))
            for ends in itertools.product(*[(iv.lo, iv.hi) for _, _, iv in intervals]):
                over = {(i, j): v for (i, j, _), v in zip(intervals, ends, strict=True)}
                verts.append([[over[(i, j)] if (i, j) in over else float(e.subs(at).evalf(17))
                               for j, e in enumerate(r)] for i, r in enumerate(mat)])
        out_v[path] = tuple(verts)
        if not intervals and not any(symbols["pi"] in e.free_symbols for r in raw[path] for e in r):
            try:
                exact[path] = tuple(
                    [[_fraction(e.xreplace({f: _rational(float(f)) for f in e.atoms(sp.Float)}).subs(fixed)
                                .subs(dict(zip(avars, map(_rational, corner), strict=True)))) for e in r]
                     for r in raw[path]]
                    for corner in itertools.product(*[(box[s.name][0], box[s.name][1]) for s in avars]))
            except ValueError:
                pass  # not exactly rational (a function of a fixed parameter, say): the float vertices only
        methods[path] = (f"the {len(verts)} matrices at the box's vertices" if not intervals else
                         f"{len(verts)} matrices: box vertices x interval end points of {len(intervals)} entries "
                         "not multi-affine in the parameters")
    for i in {int(re.match(r"^modes\[([0-9]+)\]", p).group(1)) for p in out_v}:  # type: ignore[union-attr]
        combos = 1
        for k in ("plant.A", "plant.B") if sampled else tuple("ABFG"):
            combos *= len(out_v.get(f"modes[{i}].{k}", ((),)))
        if combos > MAX_COMBINATIONS:
            raise SpecError(f"modes[{i}]", f"{combos} vertex combinations ({'A, B' if sampled else 'A, B, F, G'}) "
                            f"(at most {MAX_COMBINATIONS})")
    samples = []
    for pt in points:
        at = {symbols[n]: _rational(v) for n, v in pt.items()}
        samples.append({path: [[float(e.subs(at).evalf(17)) for e in r] for r in mat] for path, mat in exprs.items()
                        if path in out_v})
    return Family(box, out_v, methods, tuple(points), tuple(samples), exact)


def _rational(v: float) -> Any:
    """The exact sympy rational of a float (the binary number it denotes, as everywhere in exact checks)."""
    import sympy as sp

    num, den = float(v).as_integer_ratio()
    return sp.Rational(num, den)


def _fraction(e: Any) -> Fraction:
    """A sympy expression that must be a rational number, as a Fraction (raises ValueError otherwise)."""
    import sympy as sp

    q = e.xreplace({f: _rational(float(f)) for f in e.atoms(sp.Float)})  # a literal: the double it denotes
    if not isinstance(q, sp.Rational):
        raise ValueError(f"{e} is not a rational number")
    return Fraction(int(q.p), int(q.q))


def _shown_box(box: Mapping[str, tuple[float, float]]) -> str:
    return ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in box.items())


__all__ = ["MAX_PARAMETERS", "Family", "family", "map_matrices", "parameter_ranges", "parameter_values",
           "substitute", "with_values"]
