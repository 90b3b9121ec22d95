"""Spec documents from numpy matrices and python-control models (issue 17, items 5 and 6).

Each builder returns the plain YAML document as a dict (lists of floats, no numpy types), so that
``yaml.safe_dump(doc)`` writes the spec file that gives the same certificate, and :func:`certgen.analyze`
takes the dict directly. python-control is not imported: any object with array attributes ``A``, ``B``,
``C`` (and ``D``), such as ``control.StateSpace``, counts as a state-space model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from certgen.errors import SpecError

__all__ = ["is_state_space", "sampled_loop", "switched_linear"]


def is_state_space(obj: object) -> bool:
    """True for a continuous-time state-space model (python-control ``StateSpace`` or alike)."""
    if not all(hasattr(obj, k) for k in ("A", "B", "C")):
        return False
    dt = getattr(obj, "dt", 0)
    return dt in (0, None)


def _matrix(value: Any, what: str, rows: int | None = None, cols: int | None = None) -> list[list[float]]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(what, f"expected a real matrix, got {type(value).__name__}") from None
    if a.ndim == 1 and cols == 1:
        a = a.reshape(-1, 1)
    elif a.ndim == 1 and rows == 1:
        a = a.reshape(1, -1)
    elif a.ndim == 0:
        a = a.reshape(1, 1)
    if a.ndim != 2:
        raise SpecError(what, f"expected a matrix, got an array of shape {a.shape}")
    if (rows is not None and a.shape[0] != rows) or (cols is not None and a.shape[1] != cols):
        raise SpecError(what, f"expected shape {rows if rows is not None else 'n'} x "
                        f"{cols if cols is not None else 'm'}, got {a.shape[0]} x {a.shape[1]}")
    if not np.all(np.isfinite(a)):
        raise SpecError(what, "expected finite entries")
    return [[float(v) for v in row] for row in a]


def _names(names: Sequence[str] | None, n: int, prefix: str) -> list[str]:
    if names is None:
        return [f"{prefix}{i + 1}" for i in range(n)]
    if len(names) != n:
        raise SpecError("names", f"expected {n} mode names, got {len(names)}")
    return [str(s) for s in names]


def _header(name: str, kind: str, N0: float, tau_a: float | None, time_unit: str | None) -> dict[str, Any]:
    doc: dict[str, Any] = {"certgen": 1, "name": name, "kind": kind, "dwell": {"N0": N0}}
    if tau_a is not None:
        doc["dwell"]["tau_a"] = float(tau_a)
    if time_unit is not None:
        doc["units"] = {"time": time_unit}
    return doc


def switched_linear(A: Sequence[Any], *, names: Sequence[str] | None = None, jumps: Sequence[Mapping[str, Any]]
                    | None = None, name: str = "switched-linear", N0: float = 1, tau_a: float | None = None,
                    time_unit: str | None = None) -> dict[str, Any]:
    """A plain switched linear system ``x' = A_sigma x``, ``x+ = J x`` at switches, as a spec document.

    Parameters
    ----------
    A : sequence of array_like or state-space models
        One n x n matrix per mode (a state-space model contributes its ``A``; it must have no inputs that
        act, i.e. ``B = 0``, since a plant with inputs needs a controller: see :func:`sampled_loop`).
    names : sequence of str, optional
        Mode names (default ``A1``, ``A2``, ...).
    jumps : sequence of mappings, optional
        ``{"from": p, "to": q, "J": n x n}`` (``from`` and ``to`` may be omitted together: every switch).
    name, N0, tau_a, time_unit
        The spec's ``name``, ``dwell.N0``, ``dwell.tau_a`` and ``units.time``.

    Returns
    -------
    dict
        A ``kind: cascade`` document whose modes give ``A`` only; the loader adds the decoupled error
        stage (docs/derivations.md §10).
    """
    mats: list[list[list[float]]] = []
    for i, a in enumerate(A):
        if is_state_space(a):
            B = np.asarray(a.B, dtype=float)
            if B.size and np.any(B != 0):
                raise SpecError(f"modes[{i}]", "this state-space model has inputs (B != 0): a plant needs a "
                                "controller and an observer, use certgen.sampled_loop(plants, K, L)")
            a = a.A
        mats.append(_matrix(a, f"modes[{i}].A"))
    if not mats:
        raise SpecError("modes", "expected at least one mode")
    doc = _header(name, "cascade", N0, tau_a, time_unit)
    doc["modes"] = [{"name": nm, "A": m} for nm, m in zip(_names(names, len(mats), "A"), mats, strict=True)]
    if jumps:
        n = len(mats[0])
        out = []
        for j, jm in enumerate(jumps):
            entry = {k: str(jm[k]) for k in ("from", "to") if k in jm}
            entry["J"] = _matrix(jm["J"], f"jumps[{j}].J", n, n)  # type: ignore[assignment]
            out.append(entry)
        doc["jumps"] = out
    return doc


def sampled_loop(plants: Sequence[Any], K: Sequence[Any], L: Sequence[Any], *, names: Sequence[str] | None = None,
                 name: str = "loop", lambda_: float = 0.5, N0: float = 1, tau_a: float | None = None,
                 time_unit: str | None = None) -> dict[str, Any]:
    """Sampled-data output feedback (Section 4): per mode a plant, an observer gain L and a feedback gain K.

    Parameters
    ----------
    plants : sequence of state-space models or (A, B, C) triples
        ``x' = A x + B u``, ``y = C x`` per mode (a model's ``D`` must be zero: the paper's plants are
        strictly proper).
    K, L : sequence of array_like
        Controller ``u = -K z`` (m x n) and observer ``z' = A z + B u + L (y - C z)`` (n x p) gains per mode;
        python-control's ``place`` and ``lqr`` give K directly, and ``place(A.T, C.T, poles).T`` gives L.
    names, name, lambda_, N0, tau_a, time_unit
        Mode names (default ``m1``, ``m2``, ...), the spec's ``name``, ``design.lambda``, ``dwell.N0``,
        ``dwell.tau_a`` and ``units.time``.

    Returns
    -------
    dict
        A ``kind: sampled-output-feedback`` document.
    """
    if not (len(plants) == len(K) == len(L)):
        raise SpecError("modes", f"expected as many K and L as plants, got {len(plants)} plants, {len(K)} K, "
                        f"{len(L)} L")
    modes = []
    for i, (pl, k, l_) in enumerate(zip(plants, K, L, strict=True)):
        p = f"modes[{i}]"
        if is_state_space(pl):
            D = np.asarray(getattr(pl, "D", 0.0), dtype=float)
            if D.size and np.any(D != 0):
                raise SpecError(f"{p}.plant.D", "expected a strictly proper plant (D = 0)")
            A, B, C = pl.A, pl.B, pl.C
        else:
            try:
                A, B, C = pl
            except (TypeError, ValueError):
                raise SpecError(f"{p}.plant", "expected a state-space model or an (A, B, C) triple") from None
        Am = _matrix(A, f"{p}.plant.A")
        n = len(Am)
        Bm = _matrix(B, f"{p}.plant.B", n, None)
        Cm = _matrix(C, f"{p}.plant.C", None, n)
        m_in, n_out = len(Bm[0]), len(Cm)
        modes.append({"plant": {"A": Am, "B": Bm, "C": Cm},
                      "observer": {"L": _matrix(l_, f"{p}.observer.L", n, n_out)},
                      "controller": {"K": _matrix(k, f"{p}.controller.K", m_in, n)}})
    doc = _header(name, "sampled-output-feedback", N0, tau_a, time_unit)
    doc["design"] = {"lambda": float(lambda_)}
    doc["modes"] = [{"name": nm, **m} for nm, m in zip(_names(names, len(modes), "m"), modes, strict=True)]
    return doc
