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


# --- builders, python-control models, plain switched linear systems, the Result (issue 17, items 5 and 6) ----


def _claim(cert: object) -> dict[str, object]:
    d = json.loads(cert.to_json())  # type: ignore[attr-defined]
    d.pop("spec")
    return d


def test_python_control_loop_gives_the_yaml_certificate() -> None:
    """The Tabuada spec rebuilt from control.ss and control.place gains: the same certificate as its YAML."""
    import control as ct

    A = np.array([[0.0, 1.0], [-2.0, 3.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    K = ct.place(A, B, np.linalg.eigvals(np.array([[0.0, 1.0], [-1.0, -1.0]])))
    L = ct.place(A.T, C.T, [-4.0, -5.0]).T
    # the gains the spec's comment derives by hand (place is exact to rounding on this 2 x 2 problem)
    assert np.allclose(K, [[-1.0, 4.0]], atol=1e-9) and np.allclose(L, [[12.0], [54.0]], atol=1e-9)
    yaml_doc = YAML(typ="safe", pure=True).load((SPECS / "tabuada_observer.yaml").read_text())
    doc = certgen.sampled_loop([ct.ss(A, B, C, 0)], K=[yaml_doc["modes"][0]["controller"]["K"]],
                               L=[yaml_doc["modes"][0]["observer"]["L"]], names=["tabuada"],
                               name="tabuada-observer", lambda_=0.5)
    by_yaml = certgen.analyze(SPECS / "tabuada_observer.yaml", points=500, compare=False)
    by_control = certgen.analyze(doc, points=500, compare=False)
    assert _claim(by_control) == _claim(by_yaml)


def test_a_plant_with_inputs_is_not_taken_for_a_switched_system() -> None:
    import control as ct
    import pytest

    from certgen.errors import SpecError

    with pytest.raises(SpecError, match="sampled_loop"):
        certgen.analyze(ct.ss([[0.0, 1.0], [-2.0, 3.0]], [[0.0], [1.0]], [[1.0, 0.0]], 0), compare=False)
    with pytest.raises(TypeError, match="state-space"):
        certgen.analyze(42, compare=False)


PAIR = [[[0.0, 1.0], [-10.0, -1.0]], [[0.0, 1.0], [-0.1, -0.5]]]


def test_plain_switched_linear_spec_equals_its_explicit_cascade(write_spec) -> None:  # type: ignore[no-untyped-def]
    """A-only modes and J jumps are the cascade with e' = -f e + d, B = 0, J_c = [J 0] (f = 2 max(1, |A|_2))."""
    J = [[1.2, 0.0], [0.3, 0.9]]
    plain = certgen.switched_linear([np.array(a) for a in PAIR], jumps=[{"from": "A1", "to": "A2", "J": J}],
                                    name="pair")
    f = 2.0 * max(1.0, *(float(np.linalg.norm(np.array(a), 2)) for a in PAIR))
    explicit = {"certgen": 1, "name": "pair", "kind": "cascade", "dwell": {"N0": 1},
                "modes": [{"name": n, "A": a, "B": [[0.0], [0.0]], "F": [[-f]], "G": [[1.0]]}
                          for n, a in zip(("A1", "A2"), PAIR, strict=True)],
                "jumps": [{"from": "A1", "to": "A2", "J_c": [r + [0.0] for r in J]}]}
    a = _claim(certgen.analyze(plain, points=500, compare=False))
    b = _claim(certgen.analyze(explicit, points=500, compare=False))
    assert "plain switched linear modes" in str(a.pop("theorem")) and "plain" not in str(b.pop("theorem"))
    # the plain spec's guarantee says what its e and d are; the rest of it is the explicit cascade's
    ga, gb = str(a.pop("guarantee")), str(b.pop("guarantee"))
    assert ga.startswith(gb) and "for these plain modes x' = A_p x" in ga[len(gb):] and "plain" not in gb
    assert a == b


def test_plain_switched_linear_pair_keeps_its_published_bracket() -> None:
    """Pair 1 written with A alone: the MDT certificate stays within 2 % above the unstable periodic signal
    (Geromel & Colaneri's 2.7508 is the classic it must not be worse than)."""
    cert = certgen.analyze(certgen.switched_linear(PAIR), points=500)
    d = cert.dwell
    assert d is not None and d.mdt is not None and d.mdt_lower is not None
    assert d.mdt_lower.bound <= d.mdt <= 1.02 * d.mdt_lower.bound
    assert d.mdt <= 2.7508


def test_mixing_plain_and_cascade_modes_is_a_spec_error() -> None:
    import pytest

    from certgen.errors import SpecError

    doc = certgen.switched_linear(PAIR)
    doc["modes"][1].update({"B": [[0.0], [0.0]], "F": [[-1.0]], "G": [[1.0]]})
    with pytest.raises(SpecError) as exc:
        certgen.analyze(doc, compare=False)
    assert exc.value.path == "modes[1]" and "A alone" in str(exc.value)


def test_result_simulates_and_renders_its_own_analysis() -> None:
    cert = certgen.analyze(SPEC, points=500, compare=False)
    plain = certgen.analysis(SPEC, points=500, compare=False).certificate
    assert cert.to_json() == plain.to_json()
    md = cert._repr_markdown_()
    assert md.startswith(f"# Certificate: {cert.spec.name}") and f"{cert.tau_a_bound:.6g}" in md
    run = cert.simulate(t_final=3.0)
    assert run.tau_a_bound == cert.tau_a_bound and run.w_check.ok
    assert float(run.data[-1, 0]) == 3.0


def test_notebook_card_shows_the_certificate_to_its_printed_digits_and_escapes_spec_text() -> None:
    """The HTML card parses, names the verdict, prints the bound, the bracket and (sampled) the recommended
    rule to six significant digits of the JSON's numbers, and spec text cannot inject markup."""
    from html.parser import HTMLParser

    from certgen.report.html import card

    class Text(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.parts: list[str] = []
            self.tags: list[str] = []

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            self.tags.append(tag)

        def handle_data(self, data: str) -> None:
            self.parts.append(data)

    cert = certgen.analyze(SPEC, points=500, compare=False)
    html = cert._repr_html_()
    p = Text()
    p.feed(html)
    text = " ".join(" ".join(p.parts).split())
    assert p.tags[0] == "div" and "script" not in p.tags
    from certgen.numeric import fmt_up

    # the bound is a threshold a dwell must exceed: printed rounded up, never below the proved one
    assert cert.verdict in text and f"{fmt_up(cert.tau_a_bound, 6)}" in text and cert.guarantee.split()[0] in text
    assert float(fmt_up(cert.tau_a_bound, 6)) >= cert.tau_a_bound
    # a guarantee sentence with markup in it (as a hostile spec's text might carry) stays text
    hostile = cert.model_copy(update={"guarantee": "<script>alert(1)</script> & more"})
    q = Text()
    q.feed(card(hostile))
    assert "script" not in q.tags and "<script>alert(1)</script> & more" in "".join(q.parts)


def test_notebook_card_of_a_sampled_loop_names_its_recommended_rule() -> None:
    import math

    from certgen.report.html import card_context

    cert = certgen.analyze(SPECS / "tabuada_observer.yaml", points=500)
    assert cert.sampling is not None and cert.sampling.rules
    rule = cert.sampling.rules[0]
    numbers = dict(card_context(cert)["numbers"])
    label = next(k for k in numbers if k.startswith("recommended"))
    assert math.isclose(float(numbers[label].split()[0]), rule.h, rel_tol=5e-6)
    shown_min = float(numbers["its guaranteed minimum inter-event time"].split()[0])
    # rounded down to 6 digits: within one unit of the sixth digit
    assert math.isclose(shown_min, rule.min_inter_event, rel_tol=1e-5) and shown_min <= rule.min_inter_event
    # directed: the bound and the jump gain never below, the rate never above what is proved
    assert float(numbers["its ADT bound"].split()[0]) >= rule.tau_a_bound
    assert float(numbers["certified ADT bound: tau_a >"].split()[0]) >= (cert.tau_a_bound or 0.0)
