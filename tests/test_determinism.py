"""The same spec gives byte-identical certificate JSON, in one process and across processes with
different hash seeds, and every float in the JSON reads back as exactly the model's float."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from certgen.certificate import Certificate
from certgen.pipeline import Options, analyze
from tests.helpers import ROOT, SPECS

SPECS_UNDER_TEST = [SPECS / "cascade_jumps.yaml", SPECS / "sampled_double_integrator.yaml"]
# the fixed-rate rule search (about 30 s per process on the double integrator) is left out: its bytes across
# processes are compared in tests/test_time_regularised.py (test_parallel_rule_search_gives_the_same_certificate_bytes)
OPTS = Options(points=1000, rules=False)


@pytest.fixture(scope="module")
def certs() -> dict[Path, Certificate]:
    return {p: analyze(p, OPTS) for p in SPECS_UNDER_TEST}


@pytest.fixture(scope="module")
def first_runs(certs: dict[Path, Certificate]) -> dict[Path, str]:
    return {p: c.to_json() for p, c in certs.items()}


@pytest.mark.parametrize("spec", SPECS_UNDER_TEST, ids=lambda p: p.stem)
def test_repeated_runs_are_byte_identical(spec: Path, first_runs: dict[Path, str]) -> None:
    # one repeat in this process (its memos serve part of it); the subprocess test below recomputes everything
    assert analyze(spec, OPTS).to_json() == first_runs[spec]


def test_other_process_and_hash_seed_give_the_same_bytes(first_runs: dict[Path, str]) -> None:
    code = (
        "import json, sys\n"
        "from certgen.pipeline import Options, analyze\n"
        "print(json.dumps([analyze(p, Options(points=1000, rules=False)).to_json() for p in sys.argv[1:]]))\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    env.pop("CERTGEN_DEBUG", None)
    out = subprocess.run([sys.executable, "-c", code, *map(str, SPECS_UNDER_TEST)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300, check=True)
    others = json.loads(out.stdout.splitlines()[-1])
    assert others == [first_runs[p] for p in SPECS_UNDER_TEST]


def _pairs(model: object, loaded: object, where: str = "$"):  # type: ignore[no-untyped-def]
    """Yield (path, model value, JSON value) for every float leaf."""
    if isinstance(model, dict):
        assert isinstance(loaded, dict) and set(model) == set(loaded), where
        for k in model:
            yield from _pairs(model[k], loaded[k], f"{where}.{k}")
    elif isinstance(model, (list, tuple)):
        assert isinstance(loaded, list) and len(model) == len(loaded), where
        for i, (a, b) in enumerate(zip(model, loaded, strict=True)):
            yield from _pairs(a, b, f"{where}[{i}]")
    elif isinstance(model, float):
        yield where, model, loaded
    else:
        assert model == loaded, where


@pytest.mark.parametrize("spec", SPECS_UNDER_TEST, ids=lambda p: p.stem)
def test_floats_round_trip_exactly(spec: Path, certs: dict[Path, Certificate],
                                   first_runs: dict[Path, str]) -> None:
    model = certs[spec].model_dump(mode="python", by_alias=True)  # the floats the pipeline computed
    loaded = json.loads(first_runs[spec])
    floats = list(_pairs(model, loaded))
    assert len(floats) > 20, "the certificate should carry its constants as floats"
    for where, a, b in floats:
        assert isinstance(b, float) or (isinstance(b, int) and float(b) == a), where
        assert float(b) == a, (where, a, b)
        assert repr(float(b)) == repr(a), where
    # and reading the JSON back gives an equal certificate, which writes the same bytes
    back = Certificate.model_validate_json(first_runs[spec])
    # equal in everything the JSON carries (grid throughput is timing and deliberately left out)
    assert back.model_dump(mode="json") == certs[spec].model_dump(mode="json")
    assert back.to_json() == first_runs[spec]
