"""Interval arithmetic with forward-mode derivatives on sympy expression trees (never by sampling).

``enclose_derivative(expr, var, box)`` returns an interval that contains every (Clarke generalised)
partial derivative of ``expr`` with respect to ``var`` over the box, which may be unbounded
(``-inf, inf`` for all of R). Non-smooth functions use their Clarke gradients (abs: [-1, 1] at 0;
min/max: the hull over arguments that can be active). A derivative that cannot be bounded comes
back with an infinite end point: the expression is not Lipschitz in ``var`` on the box.

The node types are exactly those the whitelist parser produces: numbers, symbols, Add, Mul, integer
Pow, Pow(., 1/2), Abs, Min, Max, sign, exp, sin, cos, tanh.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

INF = math.inf


@dataclass(frozen=True)
class Interval:
    lo: float
    hi: float

    @staticmethod
    def point(v: float) -> Interval:
        return Interval(v, v)

    @property
    def is_zero(self) -> bool:
        return self.lo == 0.0 and self.hi == 0.0

    @property
    def bounded(self) -> bool:
        return math.isfinite(self.lo) and math.isfinite(self.hi)

    def __add__(self, o: Interval) -> Interval:
        return Interval(self.lo + o.lo, self.hi + o.hi)

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o: Interval) -> Interval:
        return self + (-o)

    def __mul__(self, o: Interval) -> Interval:
        if self.is_zero or o.is_zero:
            return Interval(0.0, 0.0)
        # 0 * inf = 0: the intervals stand for sets of real numbers, unbounded but finite
        ps = [_mul(a, b) for a in (self.lo, self.hi) for b in (o.lo, o.hi)]
        return Interval(min(ps), max(ps))

    def hull(self, o: Interval) -> Interval:
        return Interval(min(self.lo, o.lo), max(self.hi, o.hi))

    def contains(self, v: float) -> bool:
        return self.lo <= v <= self.hi


def _mul(a: float, b: float) -> float:
    if a == 0.0 or b == 0.0:
        return 0.0
    return a * b


def _pow(x: Interval, k: int) -> Interval:
    if k == 0:
        return Interval(1.0, 1.0)
    if k < 0:
        return _recip(_pow(x, -k))
    lo, hi = x.lo, x.hi
    cands = [lo**k if math.isfinite(lo) else (INF if k % 2 == 0 or lo > 0 else -INF),
             hi**k if math.isfinite(hi) else INF]
    if k % 2 == 0:
        if lo <= 0 <= hi:
            return Interval(0.0, max(cands))
        return Interval(min(cands), max(cands))
    return Interval(min(cands), max(cands))


def _recip(x: Interval) -> Interval:
    if x.lo <= 0 <= x.hi:
        return Interval(-INF, INF)
    a = 0.0 if math.isinf(x.hi) else 1 / x.hi
    b = 0.0 if math.isinf(x.lo) else 1 / x.lo
    return Interval(min(a, b), max(a, b))


def _mono(f: Any, x: Interval, lo_default: float, hi_default: float) -> Interval:
    lo = f(x.lo) if math.isfinite(x.lo) else lo_default
    hi = f(x.hi) if math.isfinite(x.hi) else hi_default
    return Interval(lo, hi)


Pair = tuple[Interval, Interval]  # (value, derivative)


class _Evaluator:
    def __init__(self, var: Any, box: Mapping[Any, Interval]) -> None:
        self.var = var
        self.box = box
        self.memo: dict[Any, Pair] = {}

    def ev(self, node: Any) -> Pair:
        hit = self.memo.get(node)
        if hit is None:
            hit = self._ev(node)
            self.memo[node] = hit
        return hit

    def _ev(self, node: Any) -> Pair:
        import sympy as sp

        zero = Interval(0.0, 0.0)
        if node.is_Number:
            return Interval.point(float(node)), zero
        if node.is_number:  # a constant such as E = exp(1) or sqrt(2): one ulp either side of its float
            c = float(node)
            return Interval(math.nextafter(c, -INF), math.nextafter(c, INF)), zero
        if node.is_Symbol:
            val = self.box.get(node, Interval(-INF, INF))
            return val, (Interval(1.0, 1.0) if node == self.var else zero)
        if isinstance(node, sp.Add):
            v, d = zero, zero
            for a in node.args:
                va, da = self.ev(a)
                v, d = v + va, d + da
            return v, d
        if isinstance(node, sp.Mul):
            v, d = self.ev(node.args[0])
            for a in node.args[1:]:
                va, da = self.ev(a)
                v, d = v * va, d * va + v * da
            return v, d
        if isinstance(node, sp.Pow):
            base, ex = node.args
            vb, db = self.ev(base)
            if ex.is_Integer:
                k = int(ex)
                return _pow(vb, k), (Interval.point(float(k)) * _pow(vb, k - 1)) * db if not db.is_zero else zero
            if ex == sp.Rational(1, 2):
                lo = max(vb.lo, 0.0)
                val = Interval(math.sqrt(lo), math.sqrt(vb.hi) if math.isfinite(vb.hi) else INF)
                if db.is_zero:
                    return val, zero
                return val, _recip(Interval.point(2.0) * val) * db
            if ex == sp.Rational(-1, 2):
                root = Interval(math.sqrt(max(vb.lo, 0.0)), math.sqrt(vb.hi) if math.isfinite(vb.hi) else INF)
                val = _recip(root)
                d = zero if db.is_zero else Interval.point(-0.5) * _pow(val, 3) * db
                return val, d
            raise ValueError(f"unsupported power {node}")
        if isinstance(node, sp.Abs):
            vu, du = self.ev(node.args[0])
            if vu.lo > 0:
                return vu, du
            if vu.hi < 0:
                return -vu, -du
            val = Interval(0.0, max(-vu.lo, vu.hi))
            return val, Interval(-1.0, 1.0) * du
        if isinstance(node, (sp.Min, sp.Max)):
            pairs = [self.ev(a) for a in node.args]
            is_min = isinstance(node, sp.Min)
            if is_min:
                val = Interval(min(p[0].lo for p in pairs), min(p[0].hi for p in pairs))
                active = [p for p in pairs if p[0].lo <= val.hi]
            else:
                val = Interval(max(p[0].lo for p in pairs), max(p[0].hi for p in pairs))
                active = [p for p in pairs if p[0].hi >= val.lo]
            d = active[0][1]
            for p in active[1:]:
                d = d.hull(p[1])
            return val, d
        if isinstance(node, sp.sign):
            vu, du = self.ev(node.args[0])
            if vu.lo > 0 or vu.hi < 0:
                s = 1.0 if vu.lo > 0 else -1.0
                return Interval(s, s), zero
            return Interval(-1.0, 1.0), (zero if du.is_zero else Interval(-INF, INF))
        if isinstance(node, sp.exp):
            vu, du = self.ev(node.args[0])
            val = _mono(math.exp, vu, 0.0, INF)
            return val, val * du
        if isinstance(node, (sp.sin, sp.cos)):
            vu, du = self.ev(node.args[0])
            return Interval(-1.0, 1.0), Interval(-1.0, 1.0) * du
        if isinstance(node, sp.tanh):
            vu, du = self.ev(node.args[0])
            val = _mono(math.tanh, vu, -1.0, 1.0)
            t2 = max(val.lo**2, val.hi**2)
            t2min = 0.0 if vu.lo <= 0 <= vu.hi else min(val.lo**2, val.hi**2)
            return val, Interval(1 - t2, 1 - t2min) * du
        raise ValueError(f"unsupported expression node {type(node).__name__}")


def enclose(expr: Any, box: Mapping[Any, Interval]) -> Interval:
    """An interval containing the values of ``expr`` over ``box`` (symbols absent from it range over R)."""
    return _Evaluator(None, box).ev(expr)[0]


def enclose_derivative(expr: Any, var: Any, box: Mapping[Any, Interval]) -> Interval:
    """An interval containing every Clarke partial derivative of ``expr`` in ``var`` over ``box``."""
    return _Evaluator(var, box).ev(expr)[1]


def jacobian_box(exprs: list[Any], variables: list[Any], box: Mapping[Any, Interval]) -> list[list[Interval]]:
    """Entrywise enclosure of the Jacobian of ``exprs`` with respect to ``variables`` over ``box``."""
    return [[enclose_derivative(f, v, box) for v in variables] for f in exprs]
