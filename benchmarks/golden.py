#!/usr/bin/env python3
"""Byte-for-byte comparison of certgen's outputs against another commit's (a refactor's safety net).

    python benchmarks/golden.py record DIR [--src TREE]   # write every output of TREE's certgen into DIR
    python benchmarks/golden.py compare DIR_A DIR_B       # list every file that differs
    python benchmarks/golden.py against REV               # record REV (a git worktree) and HEAD, compare

What is recorded, per shipped spec (specs/*.yaml): the exit code, stdout and stderr of
``certgen analyze SPEC -o OUT --format json,md,tex`` and every file it writes (JSON, Markdown, LaTeX,
trigger snippets); per file of tests/assets/bad: the exit code and stderr of ``certgen analyze``.
One line is masked: the grid throughput in the report footer, which is measured per run and says so
("this run; not part of the certificate"). Output directories are renamed to OUT so that two
recordings in different places compare equal. Runs two specs at a time (the machine has 2 cores).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
THROUGHPUT = re.compile(r"median [0-9.e+\-]+ points/s \(this run")


def _run(src: Path, args: list[str], cwd: Path) -> tuple[int, str, str]:
    # PYTHONSAFEPATH: without it `python -m` puts the working directory (this checkout) before PYTHONPATH, and
    # every recording ran this checkout's certgen whatever --src said
    # CERTGEN_CACHE=0: a recording computes every certificate (a result-cache hit would print a line on stderr)
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONSAFEPATH="1", COLUMNS="120", PYTHONHASHSEED="0",
               CERTGEN_CACHE="0")
    p = subprocess.run([sys.executable, "-m", "certgen", *args], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=900)
    return p.returncode, p.stdout, p.stderr


def _mask(text: str, out: Path) -> str:
    return THROUGHPUT.sub("median <masked> points/s (this run", text.replace(str(out), "OUT"))


def record(dest: Path, src: Path) -> None:
    """Write every output of the certgen in ``src`` into ``dest`` (see the module docstring)."""
    dest.mkdir(parents=True, exist_ok=True)
    specs = sorted((ROOT / "specs").glob("*.yaml"))
    bad = sorted((ROOT / "tests" / "assets" / "bad").glob("*.yaml"))

    def one_spec(spec: Path) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out"
            args = ["analyze", str(spec.relative_to(ROOT)), "-o", str(out), "--format", "json,md,tex"]
            code, so, se = _run(src, args, ROOT)
            d = dest / "specs" / spec.stem
            d.mkdir(parents=True, exist_ok=True)
            (d / "exit").write_text(f"{code}\n")
            (d / "stdout").write_text(_mask(so, out))
            (d / "stderr").write_text(_mask(se, out))
            for f in sorted(out.glob("*")) if out.exists() else []:
                (d / f.name).write_text(_mask(f.read_text(), out))

    def one_bad(spec: Path) -> None:
        code, _so, se = _run(src, ["analyze", str(spec.relative_to(ROOT))], ROOT)
        d = dest / "bad"
        d.mkdir(parents=True, exist_ok=True)
        (d / f"{spec.stem}.txt").write_text(f"exit {code}\n{se}")

    with ThreadPoolExecutor(2) as pool:
        list(pool.map(one_spec, specs))
        list(pool.map(one_bad, bad))


def compare(a: Path, b: Path) -> list[str]:
    """Relative paths of the files that differ between two recordings (or exist in only one)."""
    fa = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    fb = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    diff = sorted(str(p) for p in fa ^ fb)
    diff += sorted(str(p) for p in fa & fb if (a / p).read_bytes() != (b / p).read_bytes())
    return diff


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("dest", type=Path)
    r.add_argument("--src", type=Path, default=ROOT)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    g = sub.add_parser("against")
    g.add_argument("rev")
    ns = ap.parse_args()
    if ns.cmd == "record":
        record(ns.dest, ns.src)
        return 0
    if ns.cmd == "compare":
        a, b = ns.a, ns.b
    else:
        tmp = Path(tempfile.mkdtemp(prefix="golden-"))
        wt = tmp / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(wt), ns.rev], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            a, b = tmp / "before", tmp / "after"
            record(a, wt)
            record(b, ROOT)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=ROOT, check=False)
    diff = compare(a, b)
    for p in diff:
        print(f"differs: {p}")
    print(f"{len(diff)} files differ")
    return 1 if diff else 0


if __name__ == "__main__":
    raise SystemExit(main())
