"""The declared region of a regional spec: the box R, its coordinates and the disturbance bound.

For terms that are not globally Lipschitz (x1**3) the Jacobian enclosures are computed over R instead
of the whole space, so the LDI, the LMIs and every constant hold only while the state stays in R. The
claims built on R (levels, containment, the regional bound) live in :mod:`certgen.bounds.regional`;
docs/derivations.md §9 derives them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from certgen.errors import SpecError
from certgen.numeric import Array
from certgen.numeric.interval import INF, Interval
from certgen.spec.schema import Spec


@dataclass(frozen=True)
class Region:
    """The declared box (coordinate -> (lo, hi)) and the disturbance bound of a spec."""

    box: Mapping[str, tuple[float, float]]
    disturbance: float = 0.0

    def interval(self, name: str) -> Interval:
        lo, hi = self.box.get(name, (-INF, INF))
        return Interval(lo, hi)

    def radius(self, name: str) -> float:
        """The half-width of the largest symmetric interval about 0 inside the coordinate's range."""
        lo, hi = self.box.get(name, (-INF, INF))
        return min(-lo, hi)

    def describe(self) -> str:
        parts = [f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in sorted(self.box.items(), key=_coord_key)]
        return ", ".join(parts)


def _coord_key(item: tuple[str, object]) -> tuple[int, str, int]:
    name = item[0]
    head = name.rstrip("0123456789")
    order = {"x": 0, "e": 1, "dy": 2, "dz": 3}.get(head, 9)
    return order, head, int(name[len(head):] or 0)


def region_from_spec(spec: Spec, coords: Sequence[str], disturbance: bool = True) -> Region | None:
    """The spec's ``region`` checked against the coordinates of its kind (``None`` when absent).

    Raises
    ------
    SpecError
        ``region.box.<name>`` for an unknown coordinate or an interval that does not contain 0 in its
        interior (the LDI argument runs along the segment from the origin); ``region.disturbance`` when
        the kind has no disturbance input (``disturbance=False``).
    """
    reg = getattr(spec, "region", None)
    if reg is None:
        return None
    if not disturbance and reg.disturbance > 0:
        raise SpecError("region.disturbance", "the sampled-output-feedback kind has no external disturbance "
                        "(its only inputs are the sampling errors, bounded by the event rule); remove it")
    box: dict[str, tuple[float, float]] = {}
    for name, (lo, hi) in reg.box.items():
        if name not in coords:
            raise SpecError(f"region.box.{name}", f"unknown coordinate; expected one of {', '.join(coords)}")
        if not lo < 0 < hi:
            raise SpecError(f"region.box.{name}", f"expected [lo, hi] with lo < 0 < hi (the origin inside the "
                            f"region), got [{lo:g}, {hi:g}]")
        box[name] = (float(lo), float(hi))
    return Region(box, float(reg.disturbance))


def box_points(pts: Array, coords: Sequence[str], region: Region, extra: int = 0, seed: int = 0,
               clip: Mapping[str, tuple[float, float]] | None = None) -> Array:
    """Sample points pulled into the region: each row scaled towards the origin until its bounded
    coordinates fit (homogeneous claims and cones such as the flow set are preserved), then the ``clip``
    coordinates (e.g. the disturbance, |d_i| <= sup|d|) clipped, plus ``extra`` uniform points of the box
    (unbounded coordinates drawn from [-10, 10])."""
    lo = np.array([region.box.get(c, (-INF, INF))[0] for c in coords], dtype=float)
    hi = np.array([region.box.get(c, (-INF, INF))[1] for c in coords], dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(pts > 0, hi / pts, INF)
        down = np.where(pts < 0, lo / pts, INF)
    t = np.minimum(1.0, np.minimum(up, down).min(axis=1))
    # the product can overshoot a bound by an ulp; clipping moves the point by at most that ulp
    out = np.clip(pts * t[:, None], lo, hi)
    if extra > 0:
        rng = np.random.default_rng(seed)
        u = rng.uniform(np.where(np.isfinite(lo), lo, -10.0), np.where(np.isfinite(hi), hi, 10.0),
                        (extra, len(coords)))
        out = np.concatenate([out, u], axis=0)
    for name, (a, b) in (clip or {}).items():
        if name in coords:
            j = list(coords).index(name)
            out[:, j] = np.clip(out[:, j], a, b)
    return np.asarray(out, dtype=float)


def interval_box(region: Region | None, symbols: Mapping[str, object]) -> dict[object, Interval]:
    """The region as the ``box`` argument of certgen.numeric.interval.jacobian_box (symbol -> Interval)."""
    if region is None:
        return {}
    return {sym: region.interval(name) for name, sym in symbols.items() if name in region.box}


__all__ = ["Region", "region_from_spec", "box_points", "interval_box"]
