"""Named parameters of a spec: ``parameters: {m: {value: 1.0, range: [0.8, 1.2], unit: kg}}``.

A matrix entry may be an expression of the parameters and ``pi`` instead of a number (``"-k/m"``). It is parsed
by the whitelist parser (certgen.spec.expr: no eval, only declared names and whitelisted functions) and
evaluated at the parameters' values before the spec is validated, so every later stage sees plain numbers and
the certificate is the certificate of those values. ``range`` declares the family that ``certgen sweep``
maps; a certificate covers the values it was computed at only (``parameters`` in its JSON), never the range.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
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
    """A copy of the spec data with the parameters set to ``values`` (a sweep point); the ranges are kept, and
    a value outside its range is allowed here (a sweep may go beyond the declared family, and says so)."""
    import copy

    out = copy.deepcopy(dict(data))
    block = out.get("parameters")
    if not isinstance(block, dict):
        raise SpecError("parameters", "the spec declares no parameters to set")
    for name, v in values.items():
        if name not in block or not isinstance(block[name], dict):
            raise SpecError(f"parameters.{name}", f"no such parameter; declared: {', '.join(sorted(block))}")
        block[name]["value"] = float(v)
        rng = block[name].get("range")
        if isinstance(rng, list) and len(rng) == 2 and not rng[0] <= v <= rng[1]:
            block[name]["range"] = [min(rng[0], float(v)), max(rng[1], float(v))]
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
            memo["subs"] = {memo["symbols"][n]: sp.Float(v, 17) for n, v in values.items()}
            memo["subs"][memo["symbols"]["pi"]] = sp.pi
        symbols, subs = memo["symbols"], memo["subs"]
        expr = parse_expression(text, path, symbols)
        val = expr.subs(subs).evalf(17)
        if not val.is_real or not val.is_finite:
            raise SpecError(path, f"{text!r} is not a finite real number at {_shown(values)} (it is {val})")
        return float(val)

    def walk(node: Any, path: str) -> Any:
        if isinstance(node, dict):
            return {k: (v if k == "parameters" and path == "" else walk(v, f"{path}.{k}" if path else str(k)))
                    for k, v in node.items()}
        if isinstance(node, list):
            if node and all(isinstance(r, list) for r in node):  # a matrix: its string entries are expressions
                return [[entry(v, f"{path}[{i}][{j}]") if isinstance(v, str) else v for j, v in enumerate(row)]
                        for i, row in enumerate(node)]
            return [walk(v, f"{path}[{i}]") for i, v in enumerate(node)]
        return node

    out = walk(dict(data), "")
    assert isinstance(out, dict)
    return out


def _shown(values: Mapping[str, float]) -> str:
    return ", ".join(f"{n} = {v:g}" for n, v in values.items()) or "no parameters"


__all__ = ["MAX_PARAMETERS", "parameter_ranges", "parameter_values", "substitute", "with_values"]
