"""Random linear cascade specs for the benchmarks: m modes with n_c = n_o = n states, Hurwitz A and F.

Usage::

    python benchmarks/generate.py -n 10 -m 20 --seed 0 -o out/bench    # writes out/bench/random_n10_m20.yaml

The spec is written as JSON, which is YAML, so certgen's own loader reads it (the benchmarks load
every generated spec through ``certgen.spec.load.load_spec`` and ``certgen.model.core.build_model``).
Modes come from ``numpy.random.default_rng(seed)``: the same (n, m, seed) always gives the same spec.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def random_hurwitz(n: int, rng: np.random.Generator) -> Array:
    """A dense n x n matrix with spectral abscissa in [-1.0, -0.1]: a Gaussian matrix, shifted left."""
    g = rng.standard_normal((n, n)) / np.sqrt(n)
    shift = float(np.linalg.eigvals(g).real.max()) + rng.uniform(0.1, 1.0)
    return g - shift * np.eye(n)


def cascade_spec(n: int, m: int, seed: int = 0, n_d: int = 1) -> dict[str, object]:
    """A ``kind: cascade`` spec: x' = A x + B e, e' = F e + G d per mode, A and F Hurwitz."""
    rng = np.random.default_rng(seed)
    modes = []
    for k in range(m):
        modes.append({
            "name": f"mode{k}",
            "A": random_hurwitz(n, rng).tolist(),
            "B": (rng.standard_normal((n, n)) / np.sqrt(n)).tolist(),
            "F": random_hurwitz(n, rng).tolist(),
            "G": rng.standard_normal((n, n_d)).tolist(),
        })
    return {"certgen": 1, "name": f"random-n{n}-m{m}-seed{seed}", "kind": "cascade", "dwell": {"N0": 2},
            "modes": modes}


def write_spec(directory: Path, n: int, m: int, seed: int = 0) -> Path:
    """Write ``random_n{n}_m{m}.yaml`` into ``directory`` and return its path."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"random_n{n}_m{m}.yaml"
    path.write_text(json.dumps(cascade_spec(n, m, seed)) + "\n", encoding="utf-8")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, required=True, help="states per subsystem (n_c = n_o = n)")
    ap.add_argument("-m", type=int, required=True, help="number of modes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-o", "--out", type=Path, default=Path("out/bench"))
    args = ap.parse_args()
    print(write_spec(args.out, args.n, args.m, args.seed))


if __name__ == "__main__":
    main()
