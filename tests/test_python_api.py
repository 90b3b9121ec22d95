"""The documented Python API: certgen.analyze takes a path, a dict (numpy arrays allowed) or a Spec and gives
the certificate the YAML file gives; import certgen stays cheap."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from ruamel.yaml import YAML

import certgen
from certgen.spec.load import load_spec
from tests.helpers import SPECS

SPEC = SPECS / "cascade_two_mode.yaml"


def _numbers(cert: certgen.certificate.Certificate) -> dict[str, object]:  # type: ignore[name-defined]
    d = json.loads(cert.to_json())
    d.pop("spec")  # the provenance differs (file path and bytes vs. canonical JSON); the claim must not
    return d


def test_dict_spec_and_path_give_the_same_certificate() -> None:
    data = YAML(typ="safe", pure=True).load(SPEC.read_text())
    for mode in data["modes"]:  # a notebook would hand numpy arrays
        mode["A"] = np.array(mode["A"])
    by_path = certgen.analyze(SPEC, points=500, compare=False)
    by_dict = certgen.analyze(data, points=500, compare=False)
    by_spec = certgen.analyze(load_spec(SPEC).spec, points=500, compare=False)
    assert _numbers(by_path) == _numbers(by_dict) == _numbers(by_spec)
    assert by_dict.spec.path == "<dict>"


def test_a_bad_dict_is_a_spec_error_naming_the_path() -> None:
    from certgen.errors import SpecError

    data = YAML(typ="safe", pure=True).load(SPEC.read_text())
    data["modes"][0]["A"] = [[1.0, 2.0]]
    try:
        certgen.analyze(data, points=500, compare=False)
    except SpecError as exc:
        assert exc.path.startswith("modes[0].A") and exc.file == "<dict>"
    else:  # pragma: no cover - the assertion below reports it
        raise AssertionError("a non-square A was accepted")


def test_import_certgen_is_cheap_and_lists_its_api() -> None:
    code = "import sys, certgen; print(sorted(m for m in ('cvxpy', 'sympy', 'casadi') if m in sys.modules)); " \
           "print(dir(certgen))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.splitlines()[0] == "[]"
    assert "analyze" in out.splitlines()[1]
