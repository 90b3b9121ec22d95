"""``certgen validate`` for CI: JUnit XML, GitHub annotations, baselines; the schema and CI files we ship."""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.certificate import Certificate
from certgen.cli.app import app, run_one
from certgen.cli.validate import compare_baseline, github_annotation
from certgen.errors import SpecError
from certgen.spec.load import load_spec
from certgen.spec.yamlload import load_yaml
from tests.helpers import ASSETS, ROOT, SPECS

BAD = ASSETS / "bad"
TWO_MODE = SPECS / "cascade_two_mode.yaml"


def _specs() -> list[Path]:
    return sorted(SPECS.glob("*.yaml"))


def _spec_error(path: Path) -> SpecError:
    with pytest.raises(SpecError) as info:
        load_spec(path)
    return info.value


def test_junit_names_every_spec_with_its_outcome(tmp_path: Path) -> None:
    out = tmp_path / "out.xml"
    # one job: the recomputation below then reuses this process's design memos (the pool's own bytes are
    # compared with one job's in test_jobs_give_the_same_lines_and_junit_in_the_same_order)
    res = CliRunner().invoke(app, ["validate", str(SPECS), str(BAD), "--junit", str(out), "--points", "1000",
                                   "--jobs", "1"])
    assert res.exit_code == 2, res.output  # spec errors are the worst outcome
    suite = ET.parse(out).getroot()
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    good, bad = _specs(), sorted(BAD.glob("*.yaml"))
    assert set(cases) == {str(p) for p in good + bad}
    assert suite.get("tests") == str(len(good) + len(bad))
    for p in good:
        # independent recomputation of each shipped spec's outcome (the comparisons never change a verdict:
        # tests/test_compare_flag.py)
        code, cert, msg = run_one(p, None, 1000, None, compare=False)
        case = cases[str(p)]
        assert code in (0, 1), msg
        if code == 0:
            assert [child.tag for child in case] == ["system-out"], f"{p} is certified but its test case is not a pass"
            assert cert is not None and ("REGIONAL" in (case[0].text or "")) == cert.regional
        else:
            assert [child.tag for child in case] == ["failure"]
    for p in bad:
        children = list(cases[str(p)])
        assert [c.tag for c in children] == ["error"], p
        assert children[0].get("message") == "spec-error"
        assert str(p) in (children[0].text or "")
    assert int(suite.get("errors", "-1")) == len(bad)
    # one text line per spec
    lines = [ln for ln in res.stdout.splitlines() if ln.strip()]
    assert len(lines) == len(good) + len(bad)


def test_github_annotations_carry_file_and_line(tmp_path: Path) -> None:
    picks = [BAD / "matrix_ragged.yaml", BAD / "duplicate_key_mode.yaml", BAD / "unknown_key_hostile.yaml",
             BAD / "empty_file.yaml", BAD / "non_utf8.yaml"]
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), *map(str, picks), "--format", "github",
                                   "--points", "1000"])
    assert res.exit_code == 2
    ann = [ln for ln in res.stdout.splitlines() if ln.startswith("::")]
    assert len(ann) == len(picks), "one annotation per spec that is not certified, and no injected ones"
    for p, line in zip(picks, ann, strict=True):
        exc = _spec_error(p)
        m = re.fullmatch(r"::error file=([^,:]*)(?:,line=(\d+))?::(.*)", line)
        assert m is not None, line
        assert m.group(1) == str(p)
        assert m.group(2) == (str(exc.line) if exc.line is not None else None)
        assert m.group(3).startswith("certgen spec-error: spec error: ")
        assert (exc.path or "<document>") in m.group(3)
    assert not any("pwned" in ln and ln.startswith("::") and "unknown key" not in ln for ln in ann)


def test_github_annotation_escapes_workflow_commands() -> None:
    line = github_annotation("a,b:c.yaml", 3, "50%\nbad\r::error::x")
    assert "\n" not in line and "\r" not in line
    assert line == "::error file=a%2Cb%3Ac.yaml,line=3::50%25%0Abad%0D::error::x"


def test_not_certified_is_a_junit_failure_and_exit_1(tmp_path: Path) -> None:
    spec = tmp_path / "tight.yaml"
    spec.write_text(TWO_MODE.read_text().replace("dwell: {N0: 2}", "dwell: {N0: 2, tau_a: 1.0}"))
    out = tmp_path / "j.xml"
    res = CliRunner().invoke(app, ["validate", str(spec), "--junit", str(out), "--format", "github",
                                   "--points", "1000"])
    assert res.exit_code == 1, res.output
    assert "proposed tau_a = 1 is not above the certified bound" in res.stdout
    assert re.search(rf"^::error file={re.escape(str(spec))}::certgen not-certified: ", res.stdout, re.M)
    case = next(ET.parse(out).getroot().iter("testcase"))
    assert [c.tag for c in case] == ["failure"]


@pytest.mark.parametrize(("codes", "worst"), [
    ((0, 0), 0), ((0, 1), 1), ((1, 3, 0), 3), ((3, 2, 1), 2), ((2, 3), 2), ((1, 0, 1), 1)])
def test_worst_outcome_wins_2_over_3_over_1_over_0(codes: tuple[int, ...], worst: int, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    from certgen.errors import ExitCode
    from certgen.pipeline.run import RunResult

    files = [tmp_path / f"s{i}.yaml" for i in range(len(codes))]
    canned = {str(f): c for f, c in zip(files, codes, strict=True)}

    def fake(spec: Path, *args: object, **kwargs: object) -> RunResult:
        code = canned[str(spec)]
        return RunResult(ExitCode(code), None, f"outcome {code}", str(spec), None, None)

    monkeypatch.setattr("certgen.cli.validate.run_spec", fake)
    out = tmp_path / "j.xml"
    res = CliRunner().invoke(app, ["validate", *map(str, files), "--junit", str(out)])
    assert res.exit_code == worst
    suite = ET.parse(out).getroot()
    assert suite.get("errors") == str(sum(c in (2, 3) for c in codes))


def test_validate_without_specs_is_bad_input(tmp_path: Path) -> None:
    (tmp_path / "empty-dir").mkdir()
    assert CliRunner().invoke(app, ["validate", str(tmp_path / "empty-dir")]).exit_code == 2
    assert CliRunner().invoke(app, ["validate", str(TWO_MODE), "--format", "xml"]).exit_code == 2


# --- baselines ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def analyzed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Certificate]:
    """One ``analyze -o DIR --format json`` of the two-mode spec, and its certificate."""
    out = tmp_path_factory.mktemp("analyzed")
    res = CliRunner().invoke(app, ["analyze", str(TWO_MODE), "-o", str(out), "--format", "json",
                                   "--points", "1000"])
    assert res.exit_code == 0, res.output
    path = out / "cascade_two_mode.json"
    return path, Certificate.model_validate_json(path.read_text())


@pytest.fixture()
def baseline(analyzed: tuple[Path, Certificate], tmp_path: Path) -> Path:
    out = tmp_path / "baseline"
    out.mkdir()
    shutil.copy(analyzed[0], out / analyzed[0].name)
    return out


def _stored(baseline: Path) -> float:
    return float(json.loads((baseline / "cascade_two_mode.json").read_text())["tau_a_bound"])


def _store(baseline: Path, bound: object, verdict: object = "certified") -> None:
    path = baseline / "cascade_two_mode.json"
    data = json.loads(path.read_text())
    data["tau_a_bound"] = bound
    data["verdict"] = verdict
    path.write_text(json.dumps(data))


def test_baseline_smaller_stored_bound_is_a_regression_end_to_end(baseline: Path) -> None:
    new = _stored(baseline)  # as analyze wrote it; validate recomputes the same bound (determinism)
    stored = new * 0.5
    _store(baseline, stored)
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), "--points", "1000", "--baseline", str(baseline),
                                   "--junit", str(baseline.parent / "j.xml")])
    assert res.exit_code == 1, res.output
    assert str(TWO_MODE) in res.output and "cascade_two_mode.json" in res.output
    assert f"grew from {stored!r} to {new!r}" in res.output
    case = next(ET.parse(baseline.parent / "j.xml").getroot().iter("testcase"))
    assert [c.tag for c in case] == ["failure"]
    # still certified, with a worse bound: labelled a regression, not "not-certified"
    assert res.output.startswith("regression ") and "not-certified" not in res.output.split("\n")[0][:20]
    assert case[0].get("message") == "regression"
    # --update-baseline stores the new certificate atomically; the next run compares against it and passes
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), "--points", "1000", "--baseline", str(baseline),
                                   "--update-baseline"])
    assert res.exit_code == 1 and "baseline updated" in res.output, res.output
    assert _stored(baseline) == new and not list(baseline.glob(".*.tmp"))
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), "--points", "1000", "--baseline", str(baseline)])
    assert res.exit_code == 0, res.output


def test_update_baseline_needs_a_baseline_folder() -> None:
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), "--update-baseline"])
    assert res.exit_code == 2 and "--update-baseline needs --baseline" in res.output


def test_baseline_equal_bound_passes(analyzed: tuple[Path, Certificate], baseline: Path) -> None:
    assert compare_baseline(analyzed[1], baseline, 1e-6).code == 0
    assert compare_baseline(analyzed[1], baseline, 0.0).code == 0


def test_baseline_tolerance_is_relative(analyzed: tuple[Path, Certificate], baseline: Path) -> None:
    cert = analyzed[1]
    new = cert.tau_a_bound
    assert new is not None and new > 0
    _store(baseline, new * (1 - 1e-9))  # the new bound is about 1e-9 larger, relatively
    assert compare_baseline(cert, baseline, 1e-6).code == 0
    assert compare_baseline(cert, baseline, 1e-12).code == 1
    _store(baseline, new * (1 - 1e-3))
    v = compare_baseline(cert, baseline, 1e-6)
    assert v.code == 1 and f"grew from {new * (1 - 1e-3)!r} to {new!r}" in v.message
    assert compare_baseline(cert, baseline, 1e-2).code == 0
    _store(baseline, new * 2)  # a smaller new bound is an improvement
    assert compare_baseline(cert, baseline, 0.0).code == 0


def test_baseline_lost_certificate_or_bound_is_a_regression(analyzed: tuple[Path, Certificate],
                                                             baseline: Path) -> None:
    cert = analyzed[1]
    worse = cert.model_copy(update={"verdict": "not-certified", "reasons": ["made up"]})
    v = compare_baseline(worse, baseline, 1.0)
    assert v.code == 1 and "was certified, now not-certified" in v.message
    gone = cert.model_copy(update={"tau_a_bound": None})
    v = compare_baseline(gone, baseline, 1.0)
    assert v.code == 1 and "now there is none" in v.message
    _store(baseline, None, "not-certified")  # no stored bound: nothing to regress from
    assert compare_baseline(gone, baseline, 0.0).code == 0


@pytest.mark.parametrize("content", ["{not json", json.dumps({"verdict": "certified", "tau_a_bound": "12"}),
                                     json.dumps({"verdict": "maybe", "tau_a_bound": 1.0}),
                                     json.dumps({"tau_a_bound": 1.0}), json.dumps([1, 2])])
def test_bad_baseline_is_bad_input(analyzed: tuple[Path, Certificate], baseline: Path, content: str) -> None:
    (baseline / "cascade_two_mode.json").write_text(content)
    v = compare_baseline(analyzed[1], baseline, 1e-6)
    assert v.code == 2 and "bad baseline" in v.message and "cascade_two_mode.json" in v.message


def test_baseline_under_the_earlier_file_name_is_read_and_update_writes_the_new_one(
        analyzed: tuple[Path, Certificate], baseline: Path) -> None:
    """Migration: a baseline stored as <spec name>.json (before every file shared the stem with "_") still
    counts, the line says which file it read, and --update-baseline writes <stem>.json; the new name wins."""
    new_name = baseline / "cascade_two_mode.json"
    legacy = baseline / "cascade-two-mode.json"
    new_name.rename(legacy)
    data = json.loads(legacy.read_text())
    data["tau_a_bound"] = 0.5 * data["tau_a_bound"]
    legacy.write_text(json.dumps(data))
    v = compare_baseline(analyzed[1], baseline, 1e-6)
    assert v.code == 1 and "cascade-two-mode.json" in v.message and "earlier file name" in v.message
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), "--points", "1000", "--baseline", str(baseline),
                                   "--update-baseline"])
    assert res.exit_code == 1 and "baseline updated" in res.output, res.output
    assert json.loads(new_name.read_text())["tau_a_bound"] == analyzed[1].tau_a_bound
    # both files present: the new name is the one compared (the stale legacy file would regress)
    again = compare_baseline(analyzed[1], baseline, 1e-6)
    assert again.code == 0 and "cascade_two_mode.json" in again.message and "earlier" not in again.message


def test_missing_baseline_file_is_not_a_regression(analyzed: tuple[Path, Certificate], tmp_path: Path) -> None:
    v = compare_baseline(analyzed[1], tmp_path, 1e-6)
    assert v.code == 0 and "no baseline" in v.message
    res = CliRunner().invoke(app, ["validate", str(BAD / "empty_file.yaml"), "--baseline", str(tmp_path / "no")])
    assert res.exit_code == 2 and "not a directory" in res.output


# --- the spec schema, and the CI files we ship ----------------------------------------------------

@pytest.fixture(scope="module")
def spec_schema() -> dict[str, object]:
    res = CliRunner().invoke(app, ["schema"])
    assert res.exit_code == 0
    schema = json.loads(res.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    return schema


@pytest.mark.parametrize("spec", _specs(), ids=lambda p: p.stem)
def test_shipped_specs_validate_against_the_schema(spec: Path, spec_schema: dict[str, object]) -> None:
    data = load_yaml(spec.read_text(encoding="utf-8"), str(spec)).data
    jsonschema.validate(data, spec_schema, cls=jsonschema.Draft202012Validator)


# entry_string.yaml is not here: a matrix entry may be a string (an expression of the spec's parameters), which a
# schema cannot check; the loader rejects its unknown name (tests/test_hostile.py)
@pytest.mark.parametrize("name", ["unknown_key_top.yaml", "modes_empty.yaml", "lambda_one.yaml",
                                  "N0_below_one.yaml", "entry_bool.yaml", "objective_unknown.yaml"])
def test_schema_rejects_bad_specs_too(name: str, spec_schema: dict[str, object]) -> None:
    data = load_yaml((BAD / name).read_text(encoding="utf-8"), name).data
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, spec_schema, cls=jsonschema.Draft202012Validator)


def test_pre_commit_hook() -> None:
    hooks = YAML(typ="safe", pure=True).load((ROOT / ".pre-commit-hooks.yaml").read_text())
    (hook,) = [h for h in hooks if h["id"] == "certgen-validate"]
    assert hook["entry"] == "certgen validate"
    assert hook.get("pass_filenames", True) is True
    files = re.compile(hook["files"])
    assert files.search("specs/cascade_two_mode.yaml") and files.search("specs/sub/x.yml")
    assert not files.search("docs/ci/certgen.yml") and not files.search(".pre-commit-hooks.yaml")
    assert not files.search("specs/readme.md")


def test_github_workflow_installs_certgen_from_its_repository(tmp_path: Path) -> None:
    """The workflow's install step, run here with this checkout as the source, resolves to this package."""
    import os
    import subprocess
    import sys

    wf = YAML(typ="safe", pure=True).load((ROOT / "docs" / "ci" / "certgen.yml").read_text())
    (install,) = [s["run"] for job in wf["jobs"].values() for s in job["steps"] if "pip install" in s.get("run", "")]
    assert "${CERTGEN_SOURCE}" in install and "certgen @" in install
    cmd = install.replace("${CERTGEN_SOURCE}", f"file://{ROOT}").replace("python -m pip", f"{sys.executable} -m pip")
    report = tmp_path / "report.json"
    res = subprocess.run(f"{cmd} --dry-run --no-deps --quiet --report {report}", shell=True, capture_output=True,
                         text=True, timeout=600, env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"})
    assert res.returncode == 0, res.stderr
    import json

    names = [i["metadata"]["name"] for i in json.loads(report.read_text())["install"]]
    assert names == ["certgen"]


def test_github_workflow_runs_validate_with_junit() -> None:
    wf = YAML(typ="safe", pure=True).load((ROOT / "docs" / "ci" / "certgen.yml").read_text())
    runs = [s.get("run", "") for job in wf["jobs"].values() for s in job["steps"]]
    assert any("certgen validate" in r and "--junit" in r for r in runs)
    assert any("--format github" in r for r in runs)


def test_jobs_give_the_same_lines_and_junit_in_the_same_order(tmp_path: Path) -> None:
    """validate --jobs 2 runs the specs in worker processes; the output and the JUnit cases keep the order and
    the bytes of --jobs 1 (JUnit times aside, which are measured)."""
    import re

    specs = [str(SPECS / n) for n in ("cascade_jumps.yaml", "sampled_double_integrator.yaml",
                                      "cascade_two_mode.yaml")] + [str(BAD / "empty_file.yaml")]
    outs = {}
    for jobs in ("1", "2"):
        junit = tmp_path / f"j{jobs}.xml"
        res = CliRunner().invoke(app, ["validate", *specs, "--points", "500", "--jobs", jobs, "--junit", str(junit)])
        assert res.exit_code == 2, res.output  # the bad file wins (2 over 3 over 1 over 0)
        outs[jobs] = (res.output, re.sub(r'time="[0-9.]+"', 'time=""', junit.read_text()))
    assert outs["1"] == outs["2"]
    assert [line.split()[1] for line in outs["1"][0].splitlines()] == specs


@pytest.mark.filterwarnings("ignore")  # distributed's own shutdown and port warnings are not certgen's
def test_validate_on_a_dask_local_cluster_prints_what_the_process_pool_prints(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    specs = [str(SPECS / "cascade_jumps.yaml"), str(SPECS / "dwell_pair_2.yaml"), str(BAD / "empty_file.yaml")]
    one = CliRunner().invoke(app, ["validate", *specs, "--points", "500", "--jobs", "1",
                                   "--junit", str(tmp_path / "1.xml")])
    dask = CliRunner().invoke(app, ["validate", *specs, "--points", "500", "--jobs", "2", "--scheduler", "local",
                                    "--junit", str(tmp_path / "2.xml")])
    assert one.exit_code == dask.exit_code == 2
    assert one.stdout == dask.stdout

    def cases(p: Path) -> list[tuple[str | None, list[str]]]:
        return [(c.get("name"), [x.tag for x in c]) for c in ET.parse(p).getroot().iter("testcase")]

    assert cases(tmp_path / "1.xml") == cases(tmp_path / "2.xml")
