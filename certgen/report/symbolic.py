"""Symbolic stage: V_p and W as sympy expressions and LaTeX.

V_p is kept as a quadratic form; it is expanded into a polynomial only for n <= 4 (display), never
for large n (sympy does not scale there). Numbers are rounded for display only; the JSON keeps full
precision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from certgen.numeric import Array

EXPAND_MAX = 4
DIGITS = 4


@dataclass(frozen=True)
class SymbolicV:
    """V_p per mode and W, as LaTeX strings (sympy built them)."""

    V: dict[str, str]
    W: str


def _round_matrix(M: Array) -> object:
    import sympy as sp

    return sp.Matrix([[sp.Float(float(f"{v:.{DIGITS}g}"), DIGITS) for v in row] for row in M])


def quadratic_form(M: Array, names: list[str]) -> object:
    """v' M v as a sympy expression: expanded for len(v) <= 4, else in matrix form."""
    import sympy as sp

    n = len(names)
    if n <= EXPAND_MAX:
        v = sp.Matrix([sp.Symbol(s, real=True) for s in names])
        return sp.expand((v.T * _round_matrix(M) * v)[0, 0])
    vec = sp.MatrixSymbol(names[0].rstrip("0123456789") or "v", n, 1)
    return (vec.T * _round_matrix(M) * vec)


def lyapunov_latex(name: str, weight: float, P_o: Array, P_c: Array) -> str:
    """LaTeX of V_p(x, e) = weight e'P_o e + x'P_c x."""
    import sympy as sp

    n_o, n_c = P_o.shape[0], P_c.shape[0]
    vo = quadratic_form(P_o, [f"e{i + 1}" for i in range(n_o)])
    vc = quadratic_form(P_c, [f"x{i + 1}" for i in range(n_c)])
    w = sp.Float(float(f"{weight:.{DIGITS}g}"), DIGITS)
    if n_o <= EXPAND_MAX and n_c <= EXPAND_MAX:
        return str(sp.latex(sp.expand(w * vo + vc)))
    return f"{sp.latex(w)} \\, {sp.latex(vo)} + {sp.latex(vc)}"


def build_symbolic(names: list[str], weights: list[float], P_os: list[Array], P_cs: list[Array],
                   a: float | None, sampled: bool) -> SymbolicV:
    """V_p for each mode and W of Theorem 1 / Corollary 1 (or Theorem 2's W with the filters).

    With psi(s) = c s the function phi of eq. (defPhi) is s^2, so W = exp(2 c zeta tau) V_p^2
    (cascade) or W = exp(2 c0 zeta tau) (V_p + eta_o + eta_c)^2 (sampled, eq. constwp2), for any
    zeta in (zeta*, tau_a) (resp. (zeta*, lambda tau_a)).
    """
    V = {n: lyapunov_latex(n, w, po, pc) for n, w, po, pc in zip(names, weights, P_os, P_cs, strict=True)}
    rate = "c_0" if sampled else "a"
    value = "" if a is None else f",\\quad {rate} = {float(f'{a:.{DIGITS}g}')}"
    inner = "V_p(x, e) + \\eta_o + \\eta_c" if sampled else "V_p(x, e)"
    W = f"W(x, e, p, \\tau) = \\exp(2 {rate} \\zeta \\tau) \\left({inner}\\right)^2{value}"
    return SymbolicV(V, W)


def as_rows(M: Array) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(M)]
