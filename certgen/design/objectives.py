"""The one registry of design objectives: what each name in ``design.objective`` (and ``--objective``) does.

The names themselves are the spec contract (:data:`certgen.spec.schema.Objective`); everything an objective
changes in the pipeline is a field here, so that no stage compares objective strings of its own.

* ``lyapunov``: Q = I per block (the paper's Prop. 2 construction).
* ``max-decay``: per block the largest lambda_min(Q)/lambda_max(P), then conditioned; for sampled loops the
  D1-D3 filters on top.
* ``min-bound``: the certified bound itself is minimised (docs/derivations.md §8); it needs a per-block
  design first (Hurwitz checks and messages) and falls back to ``max-decay`` when the search fails.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass

from certgen.spec.schema import Objective


@dataclass(frozen=True)
class ObjectiveSpec:
    """What one objective does.

    Attributes
    ----------
    name:
        The spec's name for it.
    per_block:
        The objective of the per-block LMI design (P_o, P_c) it starts from or falls back to.
    searches_bound:
        True when the certified bound itself is minimised (the min-bound searches of docs/derivations.md §8).
    regional_candidate:
        Tried when a regional cascade spec leaves the objective open (the smallest regional bound wins).
    cascade_construction:
        The construction the cascade certificate's ``bounds`` entry names.
    """

    name: str
    per_block: str
    searches_bound: bool
    regional_candidate: bool
    cascade_construction: str


_PROP2 = "cascade, the paper's Prop. 2 construction (V_p = 4 nu_bar V_o + V_c, Section 3 constants)"

OBJECTIVES: dict[str, ObjectiveSpec] = {
    "lyapunov": ObjectiveSpec("lyapunov", "lyapunov", False, False, _PROP2),
    "max-decay": ObjectiveSpec("max-decay", "max-decay", False, True, _PROP2),
    "min-bound": ObjectiveSpec("min-bound", "max-decay", True, True,
                               "cascade (block-diagonal V_p = V_c + W_p-weighted V_o), ISS gains from one LMI, "
                               "bound minimised"),
}

#: the names in the order of the spec contract
NAMES: tuple[str, ...] = typing.get_args(Objective)

if tuple(OBJECTIVES) != NAMES:  # pragma: no cover - a contributor added a name to one place only
    raise ImportError(f"objective registry {tuple(OBJECTIVES)} differs from the spec's Objective {NAMES}")


def objective(name: str) -> ObjectiveSpec:
    """The registry entry of ``name`` (a KeyError names the valid ones)."""
    try:
        return OBJECTIVES[name]
    except KeyError:
        raise KeyError(f"unknown objective {name!r}; expected one of {', '.join(NAMES)}") from None
