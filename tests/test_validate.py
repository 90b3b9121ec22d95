"""``certgen validate`` for CI: JUnit XML, GitHub annotations, baselines; the schema and CI files we ship."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.cli import app, run_one
from certgen.errors import SpecError
from certgen.spec.load import load_spec
from certgen.spec.yamlload import load_yaml
from certgen.validate import github_annotation
from tests.conftest import ASSETS, ROOT, SPECS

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
    res = CliRunner().invoke(app, ["validate", str(SPECS), str(BAD), "--junit", str(out), "--points", "1000"])
    assert res.exit_code == 2, res.output  # spec errors are the worst outcome
    suite = ET.parse(out).getroot()
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    good, bad = _specs(), sorted(BAD.glob("*.yaml"))
    assert set(cases) == {str(p) for p in good + bad}
    assert suite.get("tests") == str(len(good) + len(bad))
    for p in good:
        # independent recomputation of each shipped spec's outcome
        code, cert, msg = run_one(p, None, 1000, None)
        case = cases[str(p)]
        assert code in (0, 1), msg
        if code == 0:
            assert list(case) == [], f"{p} is certified but its test case is not a pass"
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
        m = re.fullmatch(r"::error file=([^,]*)(?:,line=(\d+))?,title=([^:]*)::(.*)", line)
        assert m is not None, line
        assert m.group(1) == str(p)
        assert m.group(2) == (str(exc.line) if exc.line is not None else None)
        assert m.group(3) == "certgen spec-error"
        assert (exc.path or "<document>") in m.group(4)
    assert not any("pwned" in ln and ln.startswith("::") and "unknown key" not in ln for ln in ann)


def test_github_annotation_escapes_workflow_commands() -> None:
    line = github_annotation("a,b:c.yaml", 3, "t", "50%\nbad\r::error::x")
    assert "\n" not in line and "\r" not in line
    assert line == "::error file=a%2Cb%3Ac.yaml,line=3,title=t::50%25%0Abad%0D::error::x"


def test_not_certified_is_a_junit_failure_and_exit_1(tmp_path: Path) -> None:
    spec = tmp_path / "tight.yaml"
    spec.write_text(TWO_MODE.read_text().replace("dwell: {N0: 2}", "dwell: {N0: 2, tau_a: 1.0}"))
    out = tmp_path / "j.xml"
    res = CliRunner().invoke(app, ["validate", str(spec), "--junit", str(out), "--format", "github",
                                   "--points", "1000"])
    assert res.exit_code == 1, res.output
    assert "proposed tau_a = 1 is not above the certified bound" in res.stdout
    assert re.search(rf"^::error file={re.escape(str(spec))},title=certgen not-certified::", res.stdout, re.M)
    case = next(ET.parse(out).getroot().iter("testcase"))
    assert [c.tag for c in case] == ["failure"]


def test_severity_order_spec_error_over_failure_over_not_certified(tmp_path: Path) -> None:
    tight = tmp_path / "tight.yaml"
    tight.write_text(TWO_MODE.read_text().replace("dwell: {N0: 2}", "dwell: {N0: 2, tau_a: 1.0}"))
    runner = CliRunner()
    assert runner.invoke(app, ["validate", str(TWO_MODE), "--points", "1000"]).exit_code == 0
    assert runner.invoke(app, ["validate", str(TWO_MODE), str(tight), "--points", "1000"]).exit_code == 1
    assert runner.invoke(app, ["validate", str(tight), str(BAD / "empty_file.yaml"),
                               "--points", "1000"]).exit_code == 2
    assert runner.invoke(app, ["validate", str(tmp_path / "empty-dir")]).exit_code == 2


# --- baselines ------------------------------------------------------------------------------------

@pytest.fixture()
def baseline(tmp_path: Path) -> Path:
    out = tmp_path / "baseline"
    res = CliRunner().invoke(app, ["analyze", str(TWO_MODE), "-o", str(out), "--format", "json",
                                   "--points", "1000"])
    assert res.exit_code == 0, res.output
    return out


def _stored(baseline: Path) -> float:
    return float(json.loads((baseline / "cascade-two-mode.json").read_text())["tau_a_bound"])


def _store(baseline: Path, bound: float) -> None:
    path = baseline / "cascade-two-mode.json"
    data = json.loads(path.read_text())
    data["tau_a_bound"] = bound
    path.write_text(json.dumps(data))


def _validate(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, ["validate", str(TWO_MODE), "--points", "1000", *args])
    return res.exit_code, res.output


def test_baseline_unchanged_passes(baseline: Path) -> None:
    code, out = _validate("--baseline", str(baseline))
    assert code == 0, out


def test_baseline_smaller_stored_bound_is_a_regression(baseline: Path) -> None:
    new = _stored(baseline)  # as analyze wrote it; validate recomputes the same bound
    stored = new * 0.5
    _store(baseline, stored)
    code, out = _validate("--baseline", str(baseline))
    assert code == 1, out
    assert "cascade-two-mode.json" in out and str(TWO_MODE) in out
    assert f"grew from {stored!r} to {new!r}" in out


def test_baseline_tolerance_is_relative(baseline: Path) -> None:
    new = _stored(baseline)
    _store(baseline, new * (1 - 1e-9))  # the new bound is 1e-9 larger, relatively
    assert _validate("--baseline", str(baseline))[0] == 0
    assert _validate("--baseline", str(baseline), "--tolerance", "1e-12")[0] == 1
    _store(baseline, new * (1 - 1e-3))
    assert _validate("--baseline", str(baseline))[0] == 1
    assert _validate("--baseline", str(baseline), "--tolerance", "1e-2")[0] == 0


def test_baseline_lost_certificate_is_a_regression(baseline: Path, tmp_path: Path) -> None:
    spec = tmp_path / "tight.yaml"
    spec.write_text(TWO_MODE.read_text().replace("dwell: {N0: 2}", "dwell: {N0: 2, tau_a: 1.0}"))
    res = CliRunner().invoke(app, ["validate", str(spec), "--points", "1000", "--baseline", str(baseline),
                                   "--tolerance", "1.0"])
    assert res.exit_code == 1
    assert "was certified, now not-certified" in res.output


def test_baseline_missing_file_is_not_a_regression_but_a_bad_one_is_bad_input(baseline: Path) -> None:
    empty = baseline.parent / "empty"
    empty.mkdir()
    assert _validate("--baseline", str(empty))[0] == 0
    (baseline / "cascade-two-mode.json").write_text("{not json")
    code, out = _validate("--baseline", str(baseline))
    assert code == 2 and "bad baseline" in out
    (baseline / "cascade-two-mode.json").write_text(json.dumps({"verdict": "certified", "tau_a_bound": "12"}))
    assert _validate("--baseline", str(baseline))[0] == 2
    assert _validate("--baseline", str(baseline / "nope"))[0] == 2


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


@pytest.mark.parametrize("name", ["unknown_key_top.yaml", "modes_empty.yaml", "lambda_one.yaml",
                                  "N0_below_one.yaml", "entry_string.yaml", "objective_unknown.yaml"])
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


def test_github_workflow_runs_validate_with_junit() -> None:
    wf = YAML(typ="safe", pure=True).load((ROOT / "docs" / "ci" / "certgen.yml").read_text())
    runs = [s.get("run", "") for job in wf["jobs"].values() for s in job["steps"]]
    assert any("certgen validate" in r and "--junit" in r for r in runs)
    assert any("--format github" in r for r in runs)
