"""docs/python_api.md is a notebook-style example: every python block runs, in order, in one namespace, and its
own assertions (the bracket, the W check, h*) must hold."""

from __future__ import annotations

import re

from tests.helpers import ROOT


def test_python_api_page_runs() -> None:
    text = (ROOT / "docs" / "python_api.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.DOTALL)
    assert len(blocks) == 3
    ns: dict[str, object] = {}
    for i, code in enumerate(blocks):
        exec(compile(code, f"docs/python_api.md[block {i}]", "exec"), ns)  # our own documentation
    assert ns["cert"].verdict == "certified"  # type: ignore[attr-defined]
