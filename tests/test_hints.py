"""Failure messages say what to try (issue 17, item 4): each hint is checked against the change it proposes,
so that a hint that does not help would fail here."""

from __future__ import annotations

from ruamel.yaml import YAML

import certgen
from tests.helpers import SPECS

L4_SLIP = {
    "certgen": 1, "name": "l4-slip", "kind": "sampled-output-feedback", "dwell": {"N0": 1},
    "design": {"lambda": 0.5},
    "modes": [{"name": "m1",
               "plant": {"f": ["x2", "-x1 - x2 + 0.5*sin(x1) + u1"], "h": ["x1"]},
               "observer": {"f": ["z2 + 3*(y1 - z1)", "-z1 - z2 + u1 + 2*(y1 - z1)"]},
               "controller": {"k": ["-z1 - z2"]}}],
}


def test_l4_failure_says_to_copy_the_measured_term_and_doing_so_certifies() -> None:
    cert = certgen.analyze(L4_SLIP, points=500, compare=False)
    assert cert.verdict == "not-certified"
    msg = " ".join(cert.reasons)
    assert "(L4)" in msg and "sin(y1) in the observer" in msg
    # the hint applied: the observer copies 0.5 sin(x1) as 0.5 sin(y1), and the mode certifies
    doc = {**L4_SLIP, "modes": [{**L4_SLIP["modes"][0],  # type: ignore[dict-item]
                                 "observer": {"f": ["z2 + 3*(y1 - z1)",
                                                    "-z1 - z2 + 0.5*sin(y1) + u1 + 2*(y1 - z1)"]}}]}
    assert certgen.analyze(doc, points=500, compare=False).verdict == "certified"


def _regional(box_scale: float) -> dict[str, object]:
    doc = YAML(typ="safe", pure=True).load((SPECS / "cascade_regional.yaml").read_text())
    doc["region"]["box"] = {k: [box_scale * v[0], box_scale * v[1]] for k, v in doc["region"]["box"].items()}
    return doc  # type: ignore[no-any-return]


def test_an_enclosure_without_common_lyapunov_function_suggests_a_smaller_box() -> None:
    big = certgen.analyze(_regional(4.0), points=500, compare=False)
    assert big.verdict == "not-certified"
    assert any("a smaller region.box" in r for r in big.reasons), big.reasons
    # and the advice works: the shipped box (a quarter of the size) certifies
    assert certgen.analyze(_regional(1.0), points=500, compare=False).verdict == "certified"


def test_an_unstable_plain_mode_says_the_theorems_need_stable_modes() -> None:
    cert = certgen.analyze(certgen.switched_linear([[[0.0, 1.0], [-10.0, 1.0]], [[0.0, 1.0], [-0.1, -0.5]]]),
                           points=500, compare=False)
    assert cert.verdict == "not-certified"
    assert any("not Hurwitz" in r and "try: a Hurwitz A" in r for r in cert.reasons), cert.reasons
