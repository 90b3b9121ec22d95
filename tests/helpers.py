"""Shared test helpers: repository paths and a certificate's V_p matrix (fixtures live in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"
ASSETS = Path(__file__).resolve().parent / "assets"


def vp_matrix(cert: object, i: int) -> np.ndarray:
    """M_p = blkdiag(P_c, weight P_o) of mode i, read from a certificate (V_p(x, e) = z'M_p z)."""
    m = cert.modes[i]  # type: ignore[attr-defined]
    Pc, Po = np.array(m.P_c), np.array(m.P_o)
    nc, no = len(Pc), len(Po)
    M = np.zeros((nc + no, nc + no))
    M[:nc, :nc] = Pc
    M[nc:, nc:] = m.weight * Po
    return M
