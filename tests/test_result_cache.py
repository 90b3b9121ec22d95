"""The result cache (certgen.pipeline.result_cache): a hit is the certificate the analysis computes, byte for byte,
used only after its claims re-verify; a tampered or unreadable entry is recomputed; the key follows every input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from certgen.pipeline import result_cache
from certgen.pipeline.api import run_analysis
from certgen.pipeline.options import Options
from certgen.spec.load import load_spec

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "cascade_three_mode.yaml"
OPTS = Options(compare=False, points=500, cache=True)


@pytest.fixture()
def cache_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The cache turned on, in a directory of this test only."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv(result_cache.CACHE_ENV, "1")
    return tmp_path / "xdg" / "certgen" / "results"


def _no_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any Clarabel solve from here on fails the test (a hit must not solve anything)."""
    from cvxpy.reductions.solvers.conic_solvers import clarabel_conif

    def boom(*_: object, **__: object) -> None:
        raise AssertionError("a cache hit ran the solver")

    monkeypatch.setattr(clarabel_conif.CLARABEL, "solve_via_data", boom)


def test_a_hit_is_the_computed_certificate_and_solves_nothing(cache_on: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    loaded = load_spec(SPEC)
    first = run_analysis(loaded, OPTS)
    assert first.cached == ""
    assert first.certificate.verdict == "certified"
    entries = list(cache_on.glob("*.json"))
    assert len(entries) == 1
    assert json.loads(entries[0].read_text(encoding="utf-8")) == json.loads(first.certificate.to_json())
    _no_solver(monkeypatch)
    second = run_analysis(load_spec(SPEC), OPTS)
    assert second.cached.startswith("verdict: VERIFIED")
    assert second.certificate.to_json() == first.certificate.to_json()
    # the same object, down to the order of its mappings (mode order, which the summary prints), except the grid
    # checks' throughput, a timing of the run that computed them (not in the JSON)
    timing = {"checks": {"__all__": {"rate"}}}
    assert second.certificate.model_dump(exclude=timing) == first.certificate.model_dump(exclude=timing)
    assert json.dumps(second.certificate.model_dump(exclude=timing)) == json.dumps(
        first.certificate.model_dump(exclude=timing))


def test_a_tampered_entry_is_recomputed(cache_on: Path) -> None:
    loaded = load_spec(SPEC)
    good = run_analysis(loaded, OPTS).certificate
    entry = next(cache_on.glob("*.json"))
    doc = json.loads(entry.read_text(encoding="utf-8"))
    assert doc["tau_a_bound"] > 0
    doc["tau_a_bound"] = doc["tau_a_bound"] / 2  # a smaller bound than the V_p prove: verify must refuse it
    entry.write_text(json.dumps(doc), encoding="utf-8")
    again = run_analysis(load_spec(SPEC), OPTS)
    assert again.cached == ""  # recomputed, not served
    assert again.certificate.to_json() == good.to_json()
    # and the good one stored in its place
    assert json.loads(entry.read_text(encoding="utf-8")) == json.loads(good.to_json())


@pytest.mark.parametrize("junk", [b"", b"{not json", b'{"certgen_version": 1}'])
def test_an_unreadable_entry_is_recomputed(cache_on: Path, junk: bytes) -> None:
    loaded = load_spec(SPEC)
    cache_on.mkdir(parents=True, exist_ok=True)
    (cache_on / f"{result_cache.cache_key(loaded, OPTS)}.json").write_bytes(junk)
    res = run_analysis(loaded, OPTS)
    assert res.cached == ""
    assert res.certificate.verdict == "certified"


def test_the_key_follows_every_input(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    loaded = load_spec(SPEC)
    base = result_cache.cache_key(loaded, OPTS)
    assert result_cache.cache_key(load_spec(SPEC), OPTS) == base  # deterministic
    # where the work runs does not change the certificate, so it is not in the key
    assert result_cache.cache_key(loaded, Options(compare=False, points=500, cache=True, parallel=True)) == base
    for other in (Options(compare=False, points=501, cache=True), Options(compare=True, points=500, cache=True),
                  Options(compare=False, points=500, tau_a=3.0, cache=True),
                  Options(compare=False, points=500, objective="max-decay", cache=True)):
        assert result_cache.cache_key(loaded, other) != base, other
    # the spec's bytes (a comment is an edit: the certificate records the file's sha256) and its path
    edited = tmp_path / SPEC.name
    edited.write_text(SPEC.read_text(encoding="utf-8") + "\n# a comment\n", encoding="utf-8")
    assert result_cache.cache_key(load_spec(edited), OPTS) != base
    copy = tmp_path / "copy.yaml"
    copy.write_bytes(SPEC.read_bytes())
    assert result_cache.cache_key(load_spec(copy), OPTS) != base
    # another certgen (its source files) or another library version
    monkeypatch.setattr(result_cache, "fingerprint", lambda: "another build")
    assert result_cache.cache_key(loaded, OPTS) != base


def test_the_fingerprint_reads_certgen_sources_and_library_versions(monkeypatch: pytest.MonkeyPatch) -> None:
    from importlib import metadata

    real = result_cache.fingerprint()
    assert len(real) == 64
    result_cache.fingerprint.cache_clear()
    version = metadata.version

    def other(name: str) -> str:
        return "0.0.0-test" if name == "clarabel" else version(name)

    monkeypatch.setattr(metadata, "version", other)
    try:
        assert result_cache.fingerprint() != real
    finally:
        result_cache.fingerprint.cache_clear()


def test_off_by_environment_and_for_library_calls(cache_on: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    loaded = load_spec(SPEC)
    run_analysis(loaded, Options(compare=False, points=500))  # library default: no cache
    assert not cache_on.exists() or not list(cache_on.glob("*.json"))
    monkeypatch.setenv(result_cache.CACHE_ENV, "0")
    run_analysis(loaded, OPTS)
    assert not cache_on.exists() or not list(cache_on.glob("*.json"))


def _cli(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "certgen", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)


def test_cli_second_run_says_so_and_prints_the_same(tmp_path: Path) -> None:
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "xdg"), CERTGEN_CACHE="1", COLUMNS="120")
    args = ["analyze", str(SPEC), "--no-compare", "--points", "500", "-o", str(tmp_path / "out"), "--format", "json"]
    first = _cli(args, env)
    second = _cli(args, env)
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    assert "result cache" not in first.stderr
    assert "certificate from the result cache" in second.stderr and "VERIFIED" in second.stderr
    assert first.stdout == second.stdout
    third = _cli([*args, "--no-cache"], env)
    assert "result cache" not in third.stderr
    assert third.stdout == first.stdout
    validate = ["validate", str(SPEC), "--points", "500", "--jobs", "1"]
    v1, v2 = _cli(validate, env), _cli(validate, env)
    assert v1.returncode == v2.returncode == 0
    assert v1.stdout == v2.stdout
    assert "1 of 1 certificates came from the result cache" in v2.stderr
