"""Exact verification in rational arithmetic: the inequalities that carry the constants of the bound.

Each float (P entries rounded to 15 significant digits, system matrices, rates, gains) is converted
to the rational it denotes exactly (``Fraction(float)``); the matrix inequality is then assembled and
tested with an LDL^T factorisation in ``fractions.Fraction``: a symmetric matrix whose exactly-zero
rows are dropped and whose remaining pivots are all positive is positive semidefinite. A pass is a
proof for the rounded data; a fail only means the proof did not go through (the numeric check
stands, as ``passed``). Used up to n = 12 (cost grows with the size of the rationals).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

import numpy as np

from certgen.numeric import Array

Q = list[list[Fraction]]
MAX_DIM = 24


def frac(M: Array | Sequence[Sequence[float]], digits: int | None = None) -> Q:
    """Exact rationals of a float matrix (optionally rounded to ``digits`` significant digits first)."""
    A = np.atleast_2d(np.asarray(M, dtype=float))
    if digits is not None:
        A = np.array([[float(f"{v:.{digits - 1}e}") for v in row] for row in A])
    return [[Fraction(float(v)) for v in row] for row in A]


def sym_round(P: Array, digits: int = 15) -> Q:
    """P rounded and made exactly symmetric (upper triangle mirrored)."""
    R = frac(P, digits)
    n = len(R)
    for i in range(n):
        for j in range(i):
            R[i][j] = R[j][i]
    return R


def mul(A: Q, B: Q) -> Q:
    return [[sum((A[i][k] * B[k][j] for k in range(len(B))), Fraction(0)) for j in range(len(B[0]))]
            for i in range(len(A))]


def tr(A: Q) -> Q:
    return [list(r) for r in zip(*A, strict=True)]


def add(*Ms: Q) -> Q:
    out = [list(r) for r in Ms[0]]
    for M in Ms[1:]:
        for i, row in enumerate(M):
            for j, v in enumerate(row):
                out[i][j] += v
    return out


def scale(c: Fraction, A: Q) -> Q:
    return [[c * v for v in row] for row in A]


def zeros(r: int, c: int) -> Q:
    return [[Fraction(0)] * c for _ in range(r)]


def eye(n: int) -> Q:
    return [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]


def block(rows: list[list[Q]]) -> Q:
    out: Q = []
    for brow in rows:
        for i in range(len(brow[0])):
            out.append([v for B in brow for v in B[i]])
    return out


def psd(M: Q) -> bool:
    """Exact: True proves M (symmetric) is positive semidefinite; False means the LDL^T test failed
    (a non-positive pivot on the rows that are not identically zero)."""
    n = len(M)
    if n == 0:
        return True
    if any(M[i][j] != M[j][i] for i in range(n) for j in range(i)):
        return False
    keep = [i for i in range(n) if any(v != 0 for v in M[i])]
    A = [[M[i][j] for j in keep] for i in keep]
    m = len(A)
    for k in range(m):
        piv = A[k][k]
        if piv <= 0:
            return False
        for i in range(k + 1, m):
            if A[i][k] == 0:
                continue
            f = A[i][k] / piv
            for j in range(k + 1, m):
                A[i][j] -= f * A[k][j]
            A[i][k] = Fraction(0)
    return True


def pd(M: Q) -> bool:
    """Exact: True proves M is positive definite (all LDL^T pivots positive, no row dropped)."""
    return all(any(v != 0 for v in row) for row in M) and psd(M)


def lyapunov_form(A: Q, P: Q) -> Q:
    """A'P + PA."""
    return add(mul(tr(A), P), mul(P, A))
