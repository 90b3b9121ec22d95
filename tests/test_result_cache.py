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
    assert again.cached == "" and again.cache_rejected  # recomputed, not served, and the command can say so
    assert again.certificate.to_json() == good.to_json()
    assert not run_analysis(load_spec(SPEC), OPTS).cache_rejected  # the replaced entry is a plain hit
    # and the good one stored in its place
    assert json.loads(entry.read_text(encoding="utf-8")) == json.loads(good.to_json())


FAMILY = ROOT / "specs" / "msd_family.yaml"


@pytest.mark.parametrize(("spec", "edit", "why"), [
    # a claim verify does not re-derive from the bound alone: the per-mode ADT bounds (a proved claim since stop 35)
    (SPEC, lambda d: d["mode_dependent_adt"].update({k: 1e-9 for k in d["mode_dependent_adt"]}), "mode-dependent"),
    # the claim's scope: a widened parameter box (certgen verify refuses the pair as input; so does a hit)
    (FAMILY, lambda d: d["parameter_box"].update({k: [v[0] / 10, v[1] * 10] for k, v in d["parameter_box"].items()}),
     "box"),
    # another mode order or a refusal dressed as a certificate
    (SPEC, lambda d: d["modes"].reverse(), "modes"),
    (SPEC, lambda d: d.update(verdict="not-certified"), "verdict"),
])
def test_an_entry_whose_claims_or_scope_do_not_verify_is_recomputed(cache_on: Path, spec: Path, edit: object,
                                                                    why: str) -> None:
    good = run_analysis(load_spec(spec), OPTS).certificate
    entry = next(cache_on.glob("*.json"))
    doc = json.loads(entry.read_text(encoding="utf-8"))
    edit(doc)  # type: ignore[operator]
    entry.write_text(json.dumps(doc), encoding="utf-8")
    again = run_analysis(load_spec(spec), OPTS)
    assert again.cached == "", why
    assert again.certificate.to_json() == good.to_json()


def test_a_refusal_is_not_stored(cache_on: Path) -> None:
    res = run_analysis(load_spec(SPEC), Options(compare=False, points=500, tau_a=1e-8, cache=True))
    assert res.certificate.verdict == "not-certified"
    assert not cache_on.exists() or not list(cache_on.glob("*.json"))


@pytest.mark.parametrize("junk", [b"", b"{not json", b'{"certgen_version": 1}'])
def test_an_unreadable_entry_is_recomputed(cache_on: Path, junk: bytes) -> None:
    loaded = load_spec(SPEC)
    cache_on.mkdir(parents=True, exist_ok=True)
    entry = cache_on / f"{result_cache.cache_key(loaded, OPTS)}.json"
    entry.write_bytes(junk)
    res = run_analysis(loaded, OPTS)
    assert res.cached == ""
    assert res.certificate.verdict == "certified"
    assert json.loads(entry.read_text(encoding="utf-8")) == json.loads(res.certificate.to_json())  # replaced


def test_an_entry_that_cannot_be_removed_or_written_is_no_error(cache_on: Path, monkeypatch: pytest.MonkeyPatch
                                                                ) -> None:
    """A read-only cache (or file system): the analysis runs and says nothing went wrong."""
    loaded = load_spec(SPEC)
    cache_on.mkdir(parents=True, exist_ok=True)
    (cache_on / f"{result_cache.cache_key(loaded, OPTS)}.json").write_bytes(b"{broken")

    def refuse(*_: object, **__: object) -> None:
        raise PermissionError("read-only")

    monkeypatch.setattr(Path, "unlink", refuse)
    monkeypatch.setattr("certgen.numeric.cachedir.write_atomically", refuse)
    res = run_analysis(loaded, OPTS)
    assert res.cached == "" and res.certificate.verdict == "certified"


def test_parents_made_under_a_group_umask_are_tightened(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """makedirs gives the parents it creates the umask's mode (0775 under 002); the chain is set to 0700, not refused
    (the grid kernels' cache would otherwise be off for every user with umask 002)."""
    import stat

    from certgen.numeric import cachedir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    old = os.umask(0o002)
    try:
        got = cachedir.private_cache_dir("grid")
    finally:
        os.umask(old)
    assert got == str(tmp_path / "xdg" / "certgen" / "grid")
    for d in (tmp_path / "xdg" / "certgen", tmp_path / "xdg" / "certgen" / "grid"):
        assert stat.S_IMODE(os.lstat(d).st_mode) & 0o077 == 0, oct(os.lstat(d).st_mode)
    # a relative XDG_CACHE_HOME is ignored (the XDG rules), not resolved against the working directory
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cachedir.private_cache_dir("grid") == str(tmp_path / "home" / ".cache" / "certgen" / "grid")


def test_the_cache_directory_must_be_private(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from certgen.numeric import cachedir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr("tempfile.gettempdir", lambda: str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    got = cachedir.private_cache_dir("results")
    assert got == str(tmp_path / "xdg" / "certgen" / "results")
    # a group-writable directory of the chain is tightened to 0700; a symlink in it is not used (the temp fallback
    # is, when private), and neither is a directory of another owner (not testable without a second user)
    os.chmod(tmp_path / "xdg" / "certgen", 0o770)
    assert cachedir.private_cache_dir("results") == got
    assert os.lstat(tmp_path / "xdg" / "certgen").st_mode & 0o077 == 0
    os.rename(tmp_path / "xdg" / "certgen" / "results", tmp_path / "elsewhere")
    os.symlink(tmp_path / "elsewhere", tmp_path / "xdg" / "certgen" / "results")
    fallback = str(tmp_path / "tmp" / f"certgen-{os.getuid()}" / "results")
    assert cachedir.private_cache_dir("results") == fallback
    os.rename(tmp_path / "tmp" / f"certgen-{os.getuid()}", tmp_path / "tmp" / "moved")
    os.symlink(tmp_path / "tmp" / "moved", tmp_path / "tmp" / f"certgen-{os.getuid()}")
    assert cachedir.private_cache_dir("results") is None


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
    from certgen.pipeline.options import RuleRequest

    sampled = load_spec(ROOT / "specs" / "sampled_double_integrator.yaml")
    sbase = result_cache.cache_key(sampled, OPTS)
    for other in (Options(compare=False, points=500, cache=True, rule=RuleRequest("periodic", 0.1, 0.0)),
                  Options(compare=False, points=500, cache=True, rule=RuleRequest("periodic", 0.2, 0.0)),
                  Options(compare=True, points=500, cache=True, full=True),
                  Options(compare=True, points=500, cache=True, rules=False)):
        assert result_cache.cache_key(sampled, other) not in (sbase, base), other
    # a family's box taken or not, and a fixed point of it (the values are in the key)
    from certgen.spec.load import load_spec_at

    fam = result_cache.cache_key(load_spec(FAMILY), OPTS)
    assert fam != result_cache.cache_key(load_spec(FAMILY, with_family=False), OPTS)
    assert result_cache.cache_key(load_spec_at(FAMILY, {"k": 2.0}), OPTS) != result_cache.cache_key(
        load_spec_at(FAMILY, {"k": 2.5}), OPTS)
    # another certgen (its source files) or another library version
    monkeypatch.setattr(result_cache, "fingerprint", lambda: "another build")
    assert result_cache.cache_key(loaded, OPTS) != base


def test_dict_specs_that_differ_only_in_key_order_do_not_share_an_entry(cache_on: Path) -> None:
    """A dict spec hashes its data with sorted keys, but its mappings' order reaches the certificate (the order of
    ``parameters``): two such dicts get two entries, each its own certificate."""
    from ruamel.yaml import YAML

    import certgen

    doc = YAML(typ="safe", pure=True).load(FAMILY.read_text(encoding="utf-8"))
    flipped = dict(doc, parameters=dict(reversed(list(doc["parameters"].items()))))
    a = certgen.analyze(doc, compare=False, points=500, cache=True)
    b = certgen.analyze(flipped, compare=False, points=500, cache=True)
    assert list(a.parameters or {}) == list(doc["parameters"])
    assert list(b.parameters or {}) == list(flipped["parameters"])
    assert len(list(cache_on.glob("*.json"))) == 2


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
    # validate's two worker processes share the cache (each entry written atomically)
    two = str(ROOT / "specs" / "cascade_jumps.yaml")
    validate = ["validate", str(SPEC), two, "--points", "500", "--jobs", "2"]
    v1, v2 = _cli(validate, env), _cli(validate, env)
    assert v1.returncode == v2.returncode == 0
    assert v1.stdout == v2.stdout
    # the same options as analyze --no-compare --points 500 above: one entry already
    assert "1 of 2 certificates came from the result cache" in v1.stderr
    assert "2 of 2 certificates came from the result cache" in v2.stderr
    # CERTGEN_CACHE=0 as the command sees it: no hit, the same lines
    v3 = _cli(validate, dict(env, CERTGEN_CACHE="0"))
    assert "result cache" not in v3.stderr and v3.stdout == v1.stdout
