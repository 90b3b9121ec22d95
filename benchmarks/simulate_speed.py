"""Wall time of `certgen simulate` on the paper's example (issue #16 item 4), and its event counts.

    certgen simulate specs/zhang_tanwani_2019.yaml --objective max-decay --t-final 30 --x0 1,1

The command is analysis (the D1-D3 design and its checks) followed by the simulation; this script times
both, the simulation stage with each integrator (``exact``: the default fast path, ``rk45``: the Python-level
reference), and with ``--cli`` the whole command as a subprocess. Median of ``--repeat`` runs.

    .venv/bin/python benchmarks/simulate_speed.py [--repeat 3] [--cli] [--t-final 30]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from certgen.simulate.engine import SimResult

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "zhang_tanwani_2019.yaml"


def _counts(res: SimResult) -> tuple[int, int, int]:
    samp = res.stats["sampling"]
    sw = res.stats["switching"]
    assert isinstance(samp, dict) and isinstance(sw, dict)
    return samp["output"]["events"], samp["input"]["events"], sw["switches"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--t-final", type=float, default=30.0)
    ap.add_argument("--cli", action="store_true", help="also time the whole command as a subprocess")
    ap.add_argument("--integrators", default="exact,rk45")
    args = ap.parse_args()

    from certgen.pipeline.run import run_spec
    from certgen.simulate.engine import SimOptions, simulate
    from certgen.spec.load import load_spec

    t0 = time.perf_counter()
    run = run_spec(SPEC, "max-decay", 2000, None)
    t_analysis = time.perf_counter() - t0
    assert run.cert is not None, run.message
    print(f"analysis (D1-D3 design, checks): {t_analysis:.2f} s (once)")
    for integ in args.integrators.split(","):
        walls, counts = [], None
        for _ in range(args.repeat):
            loaded = load_spec(SPEC)
            t0 = time.perf_counter()
            res = simulate(loaded, run.cert, SimOptions(t_final=args.t_final, x0=(1.0, 1.0), integrator=integ))
            walls.append(time.perf_counter() - t0)
            counts = _counts(res)
        assert counts is not None
        print(f"simulate [{integ}]: median {statistics.median(walls):.3f} s of {[round(w, 3) for w in walls]}; "
              f"output events {counts[0]}, input events {counts[1]}, switches {counts[2]}")
    if args.cli:
        cmd = [str(Path(sys.executable).parent / "certgen"), "simulate", str(SPEC), "--objective", "max-decay",
               "--t-final", str(args.t_final), "--x0", "1,1"]
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            walls.append(time.perf_counter() - t0)
        lines = [ln for ln in out.stdout.splitlines() if "sampling events" in ln or "switching:" in ln]
        print(f"CLI: median {statistics.median(walls):.2f} s of {[round(w, 2) for w in walls]}")
        print("\n".join("  " + ln for ln in lines))


if __name__ == "__main__":
    main()
