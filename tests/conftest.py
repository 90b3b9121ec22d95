"""Shared fixtures: paths and a fast analysis helper."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"
ASSETS = Path(__file__).resolve().parent / "assets"


@pytest.fixture()
def write_spec(tmp_path: Path):
    """Write a YAML text to a temporary spec file and return its path."""

    def _write(text: str, name: str = "spec.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        return p

    return _write


def vp_matrix(cert: object, i: int) -> object:
    """M_p = blkdiag(P_c, weight P_o) of mode i, read from a certificate (V_p(x, e) = z'M_p z)."""
    import numpy as np

    m = cert.modes[i]  # type: ignore[attr-defined]
    Pc, Po = np.array(m.P_c), np.array(m.P_o)
    nc, no = len(Pc), len(Po)
    M = np.zeros((nc + no, nc + no))
    M[:nc, :nc] = Pc
    M[nc:, nc:] = m.weight * Po
    return M
