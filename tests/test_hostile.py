"""Hostile specs: every file of tests/assets/bad/ is a spec error (exit 2) that names the file and the
YAML path, is rejected fast, and writes nothing; any other failure is exit 3 "internal error".

The corpus has one defect per file. EXPECTED is the table of what each message must name; a file
without a row (or a row without a file) fails :func:`test_corpus_and_table_agree`.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import signal
import tempfile
import time
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruamel.yaml import YAML
from typer.testing import CliRunner

from certgen.cli.app import app, run_one
from certgen.errors import NumericalError, SpecError
from tests.helpers import ASSETS, SPECS

BAD = ASSETS / "bad"
#: generous: only there to turn a hang into a failure; rejections take milliseconds
HANG_SECONDS = 30.0
#: the slowest rejection allowed (the YAML scanner is pure Python; 10^4-deep flow nesting is the worst)
SLOWEST_ALLOWED = 5.0
DOC = r"<document>"
#: how a cascade shape error defines its dimension names (certgen.spec.load.DIMS_LEGEND, written out)
LEGEND = r"; n_c = dim x, n_o = dim e, n_d = dim d, which all modes share\)"

# file -> (regex of the YAML path as printed, regex the message must also match)
EXPECTED: dict[str, tuple[str, str]] = {
    # YAML syntax and the document as a whole
    "malformed_indent.yaml": (DOC, r"malformed YAML"),
    "malformed_unclosed_flow.yaml": (DOC, r"malformed YAML"),
    "malformed_tab_indent.yaml": (DOC, r"malformed YAML.*'\\t'"),
    "multi_document.yaml": (DOC, r"malformed YAML.*another document"),
    "yaml11_directive.yaml": (DOC, r"only YAML 1\.2.*%YAML 1\.1"),
    "empty_file.yaml": (DOC, r"the spec is empty"),
    "comments_only.yaml": (DOC, r"the spec is empty"),
    "top_level_list.yaml": (DOC, r"mapping at the top level, got list"),
    "top_level_scalar.yaml": (DOC, r"mapping at the top level, got str"),
    "non_utf8.yaml": (DOC, r"not UTF-8 text \(byte \d+\)"),
    "nul_byte.yaml": (DOC, r"malformed YAML.*#x0000"),
    # tags, anchors, aliases and keys
    "tag_python_apply.yaml": (r"certgen", r"YAML tag '.*python/object/apply:os\.system' is not allowed"),
    "tag_python_document.yaml": (DOC, r"YAML tag '.*python/object/apply:os\.system' is not allowed"),
    "tag_python_name.yaml": (r"modes\[0\]\.F", r"YAML tag '.*python/name:os\.system' is not allowed"),
    "tag_custom_local.yaml": (r"modes\[0\]\.A", r"YAML tag '!matrix' is not allowed"),
    "tag_binary.yaml": (r"name", r"YAML tag '.*binary' is not allowed"),
    "tag_timestamp.yaml": (r"description", r"YAML tag '.*timestamp' is not allowed"),
    "tag_set.yaml": (r"description", r"YAML tag '.*set' is not allowed"),
    "billion_laughs.yaml": (r"l\d", r"more than 200000 nodes after alias expansion"),
    "alias_recursive.yaml": (r"description\[0\]", r"recursive alias"),
    "merge_key.yaml": (r"modes\[1\]", r"no merge keys"),
    "duplicate_key_top.yaml": (r"name", r"duplicate key 'name'"),
    "duplicate_key_mode.yaml": (r"modes\[1\]\.A", r"duplicate key 'A'"),
    "unknown_key_top.yaml": (r"solver", r"unknown key"),
    "unknown_key_mode.yaml": (r"modes\[0\]\.H", r"unknown key"),
    "unknown_key_hostile.yaml": (r'\["x\\n::error file=pwned\.yaml,line=1::owned\\u001b\.\.\."\]', r"unknown key"),
    "key_not_string.yaml": (DOC, r"mapping key 1 must be a string"),
    "key_null.yaml": (DOC, r"mapping key None must be a string"),
    "key_sequence.yaml": (DOC, r"mapping keys must be plain strings"),
    # format version, kind, names, modes
    "version_missing.yaml": (r"certgen", r"format version 'certgen: 1', got nothing"),
    "version_wrong.yaml": (r"certgen", r"format version 'certgen: 1', got 2"),
    "version_bool.yaml": (r"certgen", r"format version 'certgen: 1', got True"),
    "version_float.yaml": (r"certgen", r"format version 'certgen: 1', got 1\.0"),
    "kind_unknown.yaml": (r"kind", r"expected one of .*got 'hybrid'"),
    "kind_list.yaml": (r"kind", r"expected one of .*got \['cascade'\]"),
    "name_path_traversal.yaml": (r"name", r"should match pattern"),
    "name_number.yaml": (r"name", r"valid string; got 42"),
    "mode_name_duplicate.yaml": (r"modes\[1\]\.name", r"duplicate mode name 'a'"),
    "modes_empty.yaml": (r"modes", r"at least 1 item"),
    "modes_missing.yaml": (r"modes", r"required key is missing"),
    "modes_mapping.yaml": (r"modes", r"valid list"),
    # values: types, shapes, numbers, sizes
    "matrix_as_string.yaml": (r"modes\[0\]\.A", r"valid list"),
    "entry_string.yaml": (r"modes\[1\]\.A\[0\]\[1\]", r"unknown name 'one'"),
    "entry_bool.yaml": (r"modes\[1\]\.G\[0\]\[0\]", r"valid number; got True"),
    "entry_null.yaml": (r"modes\[1\]\.F\[0\]\[0\]", r"valid number; got None"),
    "entry_nan.yaml": (r"modes\[0\]\.F\[0\]\[0\]", r"finite number; got nan"),
    "entry_inf.yaml": (r"modes\[1\]\.G\[0\]\[0\]", r"finite number; got -inf"),
    "entry_overflow.yaml": (r"modes\[1\]\.A\[0\]\[1\]", r"finite number; got inf"),
    "entry_huge_integer.yaml": (r"modes\[0\]\.G\[0\]\[0\]", r"too long"),
    "matrix_vector.yaml": (r"modes\[0\]\.A\[0\]", r"valid list"),
    "matrix_ragged.yaml": (r"modes\[1\]\.A", r"row 1 has 1 entries but row 0 has 2"),
    "matrix_empty_row.yaml": (r"modes\[1\]\.F\[0\]", r"at least 1 item"),
    "matrix_not_square.yaml": (r"modes\[0\]\.A", r"shape \(2, 3\); expected \(2, 2\)"),
    # the dimension names are defined in the message itself (a newcomer met n_c, n_o undefined)
    "matrix_B_wrong_rows.yaml": (r"modes\[1\]\.B", r"shape \(3, 1\); expected \(2, 1\) \(n_c x n_o = 2 x 1"
                                 + LEGEND),
    "modes_dimension_mismatch.yaml": (r"modes\[1\]\.A", r"shape \(3, 3\); expected \(2, 2\) .*" + LEGEND),
    "matrix_300x300.yaml": (r"modes\[0\]\.A\[0\]", r"more than 200 entries"),
    "string_1mb.yaml": (r"description", r"at most 4000 characters"),
    "nesting_10000.yaml": (r"description(\[0\])+", r"nested deeper than 64"),
    "nesting_mapping_10000.yaml": (r"description(\.a)+", r"nested deeper than 64"),
    # dwell and design
    "N0_below_one.yaml": (r"dwell\.N0", r"greater than or equal to 1; got 0\.5"),
    "tau_a_zero.yaml": (r"dwell\.tau_a", r"greater than 0; got 0"),
    "tau_a_negative.yaml": (r"dwell\.tau_a", r"greater than 0; got -3\.0"),
    "tau_a_nan.yaml": (r"dwell\.tau_a", r"finite number; got nan"),
    "epsilon_zero.yaml": (r"design\.epsilon", r"greater than 0"),
    "objective_unknown.yaml": (r"design\.objective", r"'lyapunov'.*'max-decay'.*got 'fastest'"),
    "lambda_one.yaml": (r"design\.lambda", r"less than 1; got 1\.0"),
    "lambda_zero.yaml": (r"design\.lambda", r"greater than 0; got 0"),
    "lambda_negative.yaml": (r"design\.lambda", r"greater than 0; got -0\.1"),
    "lambda_in_cascade.yaml": (r"design\.lambda", r"unknown key"),
    "sampled_missing_observer.yaml": (r"modes\[0\]\.observer", r"required key is missing"),
    "sampled_L_and_f.yaml": (r"modes\[0\]\.observer", r"exactly one of L"),
    # jump maps
    "jump_unknown_mode.yaml": (r"jumps\[0\]\.to", r"unknown mode 'c'"),
    "jump_same_mode.yaml": (r"jumps\[0\]", r"two different modes"),
    "jump_from_only.yaml": (r"jumps\[0\]", r"give both 'from' and 'to'"),
    "jump_wrong_shape.yaml": (r"jumps\[0\]\.J_c", r"shape \(2, 2\); expected \(2, 3\) .*" + LEGEND),
    "jump_duplicate_pair.yaml": (r"jumps\[1\]", r"second jump map"),
    "jump_d_without_epsilon.yaml": (r"design\.epsilon", r"required when a jump map has J_d != 0"),
    # given matrices and weights
    "given_P_wrong_shape.yaml": (r"modes\[0\]\.given\.P_o", r"shape \(2, 2\); expected \(1, 1\) \(square 1 x 1: "
                                 r"V_o = e'P_o e, with e of dimension 1\)"),
    "given_P_not_symmetric.yaml": (r"modes\[0\]\.given\.P_c", r"must be symmetric"),
    "given_weight_negative.yaml": (r"modes\[0\]\.given\.weight", r"greater than 0"),
    # expressions in nonlinear sampled modes (parsed by the loader through certgen.spec.expr)
    "expr_attribute.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"attribute access"),
    "expr_dunder.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"underscore"),
    "expr_lambda.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"lambda"),
    "expr_eval_call.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"function 'eval' is not allowed"),
    "expr_power_tower.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"exponent must be an integer constant"),
    "expr_undeclared.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"unknown name 'w1'"),
    "expr_observer_symbol_in_plant.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"unknown name 'z2'"),
    "expr_not_string.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"valid string"),
    "expr_nested_parens.yaml": (r"modes\[0\]\.plant\.f\[0\]", r"nested deeper than"),
    "expr_controller_plant_state.yaml": (r"modes\[0\]\.controller\.k\[0\]", r"unknown name 'x1'"),
}


def _corpus() -> list[Path]:
    return sorted(BAD.glob("*.yaml"))


def _tree(root: Path) -> dict[str, str]:
    """Every file under ``root`` with the sha256 of its bytes (directories as '<dir>')."""
    out: dict[str, str] = {}
    for p in sorted(root.rglob("*")):
        key = str(p.relative_to(root))
        out[key] = "<dir>" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@contextmanager
def _deadline(seconds: float) -> Iterator[None]:
    """Raise TimeoutError if the block runs longer than ``seconds`` (SIGALRM; main thread only)."""

    def _alarm(signum: int, frame: object) -> None:
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture()
def sandbox(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Path]:
    """A fresh cwd, TMPDIR and output folder, so that any stray write shows up in a snapshot."""
    dirs = {k: tmp_path / k for k in ("cwd", "tmp", "out")}
    for d in dirs.values():
        d.mkdir()
    monkeypatch.chdir(dirs["cwd"])
    monkeypatch.setenv("TMPDIR", str(dirs["tmp"]))
    monkeypatch.setattr(tempfile, "tempdir", str(dirs["tmp"]))
    monkeypatch.delenv("CERTGEN_DEBUG", raising=False)
    return dirs


def test_corpus_and_table_agree() -> None:
    names = {p.name for p in _corpus()}
    assert len(names) >= 45
    assert names == set(EXPECTED), {"no row": sorted(names - set(EXPECTED)), "no file": sorted(set(EXPECTED) - names)}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_cli_rejects_bad_spec_with_file_and_path(name: str, sandbox: dict[str, Path]) -> None:
    spec = BAD / name
    before = {k: _tree(v) for k, v in sandbox.items()}
    with _deadline(HANG_SECONDS):
        res = CliRunner().invoke(app, ["analyze", str(spec), "-o", str(sandbox["out"] / "reports"),
                                       "--format", "json,md,tex", "--points", "1000"])
    assert res.exit_code == 2, res.output
    path_re, msg_re = EXPECTED[name]
    out = res.output
    assert "internal error" not in out and "Traceback" not in out
    # "spec error: FILE[:LINE]: PATH: message" on one line
    m = re.search(rf"spec error: {re.escape(str(spec))}(?::\d+)?: (?P<path>{path_re}): (?P<msg>.*)$", out,
                  re.MULTILINE)
    assert m is not None, out
    assert re.search(msg_re, m.group("msg")), out
    assert out.count("\n") == 1, "a spec error is one line (a hostile key must not add lines)"
    assert {k: _tree(v) for k, v in sandbox.items()} == before, "a rejected spec wrote files"


def test_whole_corpus_in_one_process_is_fast_and_writes_nothing(sandbox: dict[str, Path]) -> None:
    files = _corpus()
    watched = {**sandbox, "corpus": BAD}
    before = {k: _tree(v) for k, v in watched.items()}
    times: dict[str, float] = {}
    for f in files:
        start = time.perf_counter()
        with _deadline(HANG_SECONDS):
            code, cert, msg = run_one(f, None, 1000, None)
        times[f.name] = time.perf_counter() - start
        assert code == 2 and cert is None, (f.name, code, msg)
        assert msg.startswith(f"spec error: {f}"), msg
    after = {k: _tree(v) for k, v in watched.items()}
    assert after == before
    assert not any(p.name == "pwned" for p in Path(sandbox["cwd"]).rglob("*"))
    slowest = max(times, key=times.__getitem__)
    print(f"\nhostile corpus: {len(files)} files rejected, slowest {times[slowest]:.3f} s ({slowest}), "
          f"total {sum(times.values()):.3f} s")
    assert times[slowest] < SLOWEST_ALLOWED


def test_loader_row_limit_matches_the_schema() -> None:
    """yamlload.MAX_ROW stops long rows while composing; it must be the schema's own bound."""
    from certgen.spec.schema import spec_json_schema
    from certgen.spec.yamlload import MAX_ROW

    text = json.dumps(spec_json_schema())
    bounds = {int(v) for v in re.findall(r'"maxItems": (\d+)', text)}
    assert MAX_ROW in bounds
    assert max(b for b in bounds if b != 4096 and b != 64) == MAX_ROW


# --- exit 2 comes only from SpecError; everything else is exit 3 "internal error" ----------------

def _raise(exc: BaseException):  # type: ignore[no-untyped-def]
    def stage(*args: object, **kwargs: object) -> None:
        raise exc

    return stage


@pytest.mark.parametrize(("target", "exc", "code", "needle"), [
    ("certgen.pipeline.run.run_analysis", RuntimeError("boom"), 3, "internal error"),
    ("certgen.pipeline.run.run_analysis", ValueError("a builtin ValueError, not a SpecError"), 3, "internal error"),
    ("certgen.pipeline.run.run_analysis", KeyError("k"), 3, "internal error"),
    ("certgen.design.lyapunov.solve_lyapunov", RuntimeError("solver exploded"), 3, "internal error"),
    ("certgen.bounds.cascade.switch_bound", ZeroDivisionError("float division by zero"), 3, "internal error"),
    ("certgen.pipeline.run.run_analysis", NumericalError("Clarabel failed"), 3, "numerical failure"),
    ("certgen.pipeline.run.run_analysis", SpecError("modes[0].A", "raised by a stage"), 2, "spec error"),
])
def test_only_spec_errors_exit_2(target: str, exc: BaseException, code: int, needle: str,
                                 sandbox: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(target, _raise(exc))
    res = CliRunner().invoke(app, ["analyze", str(SPECS / "cascade_two_mode.yaml"), "--points", "1000"])
    assert res.exit_code == code, res.output
    assert needle in res.output
    if code == 3:
        assert "spec error" not in res.output
        assert type(exc).__name__ in res.output or needle == "numerical failure"
    junit = sandbox["out"] / "j.xml"
    res = CliRunner().invoke(app, ["validate", str(SPECS / "cascade_two_mode.yaml"), "--junit", str(junit),
                                   "--points", "1000"])
    assert res.exit_code == code, res.output
    assert ("<error" in junit.read_text()) == (code in (2, 3))


def test_debug_mode_reraises_internal_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("certgen.pipeline.run.run_analysis", _raise(RuntimeError("boom")))
    monkeypatch.setenv("CERTGEN_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        run_one(SPECS / "cascade_two_mode.yaml", None, 1000, None)


# --- property-based: random documents never crash the loader -------------------------------------

_KEYS = ["certgen", "name", "kind", "modes", "A", "B", "F", "G", "dwell", "design", "N0", "tau_a", "lambda",
         "epsilon", "objective", "jumps", "from", "to", "J_c", "J_o", "J_d", "plant", "observer", "controller",
         "L", "K", "C", "f", "h", "k", "given", "P_o", "P_c", "weight", "description"]
_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**40, 10**40), st.floats(), st.sampled_from(
        [1, "cascade", "sampled-output-feedback", "x1", "m", "max-decay", "1e999", "!!python/none", "*a"]),
    st.text(max_size=12),
)
_DOCS = st.recursive(
    _SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(_KEYS) | st.text(max_size=6),
                                                                inner, max_size=6),
    max_leaves=30,
)
_SPECLIKE = st.fixed_dictionaries(
    {"certgen": st.sampled_from([1, 1, 2, True, "1"]),
     "name": st.sampled_from(["ok", "bad name", "x" * 70]),
     "kind": st.sampled_from(["cascade", "sampled-output-feedback", "other"])},
    optional={"modes": _DOCS, "dwell": _DOCS, "design": _DOCS, "jumps": _DOCS, "extra": _DOCS},
)
_RAW = st.text(alphabet=st.sampled_from(list("certgen: 1\nkind-[]{},&*!|>'\"%@`#?~.0123456789eE+ \t")) |
               st.characters(), max_size=300)


def _dump(data: object) -> str:
    buf = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buf)
    return buf.getvalue()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("hypothesis-specs")


# derandomize: the same examples on every run, so that a failure reproduces and the suite's time does not swing
# with the draw (17 s to 79 s with random examples, the largest variance of make test)
@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(doc=st.one_of(_DOCS.map(_dump), _SPECLIKE.map(_dump), _RAW))
def test_random_documents_exit_0_1_or_2(doc: str, scratch: Path) -> None:
    path = scratch / "random.yaml"
    path.write_text(doc, encoding="utf-8", errors="surrogatepass")
    code, cert, msg = run_one(path, None, 1000, None)
    assert code in (0, 1, 2), msg
    assert "internal error" not in msg and "Traceback" not in msg
    if code == 2:
        assert msg.startswith(f"spec error: {path}")


_BASE = YAML(typ="safe", pure=True).load((SPECS / "cascade_two_mode.yaml").read_text())


def _leaves(node: object, out: list[tuple[object, object]]) -> list[tuple[object, object]]:
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in list(items):
        if isinstance(v, (dict, list)) and v:
            _leaves(v, out)
        else:
            out.append((node, k))
    return out


def _mutate(seed: list[tuple[int, object]]) -> object:
    """The shipped two-mode cascade with some leaves replaced or dropped, or a key added.

    Most leaves are matrix entries, so most mutations keep the spec valid but change its numbers.
    """
    import copy

    doc = copy.deepcopy(_BASE)
    for pick, value in seed:
        leaves = _leaves(doc, [])
        # a multiplicative hash spreads hypothesis's favourite small integers over all leaves
        parent, k = leaves[(pick * 2654435761) % 4294967296 % len(leaves)]
        if value == "<drop>":
            del parent[k]  # type: ignore[attr-defined]
        elif value == "<add>" and isinstance(parent, dict):
            parent["unexpected"] = 1
        else:
            parent[k] = copy.deepcopy(value)  # type: ignore[index]
    return doc


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.lists(st.tuples(st.integers(0, 10**6), st.one_of(
    st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.integers(-5, 5),
    st.sampled_from(["<drop>", "<add>", None, "x", [], {}, [[1.0]], float("nan")]))), min_size=1, max_size=3))
def test_mutated_specs_never_crash(seed: list[tuple[int, object]], scratch: Path) -> None:
    path = scratch / "mutated.yaml"
    path.write_text(_dump(_mutate(seed)), encoding="utf-8")
    # the comparisons (about 1 s per valid spec) run on one example in four, picked by the seed, so that they
    # meet mutated numbers too without tripling the test's cost
    compare = zlib.crc32(repr(seed).encode()) % 4 == 0
    code, cert, msg = run_one(path, None, 200, None, compare)
    # a mutated spec may be valid, and then a numerical failure (exit 3) is a legitimate outcome;
    # an internal error never is
    assert code in (0, 1, 2, 3)
    assert "internal error" not in msg, msg
    assert (cert is None) == (code in (2, 3))


def test_environment_is_untouched_by_the_corpus() -> None:
    """The corpus must not have been written to by any test (e.g. by a report writer)."""
    assert all(os.access(p, os.R_OK) for p in _corpus())
    assert not any(p.name == "pwned" for p in Path.cwd().iterdir())
