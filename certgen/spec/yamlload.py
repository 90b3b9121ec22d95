"""YAML to plain Python data, safely, with the line of every node.

We compose the node graph with ruamel.yaml and construct the data ourselves: only the core tags
(map, seq, str, int, float, bool, null) are accepted, duplicate keys are errors, and the number of
nodes visited is bounded, so tags such as ``!!python/object`` and alias bombs fail fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from certgen.errors import SpecError

MAX_BYTES = 2_000_000
MAX_NODES = 200_000
MAX_DEPTH = 64

_CORE = "tag:yaml.org,2002:"


@dataclass(frozen=True)
class LoadedYaml:
    """Plain data plus the 1-based line of each YAML path (``modes[1].plant.A``)."""

    data: Any
    lines: dict[str, int]

    def line(self, path: str) -> int | None:
        """Line of ``path``, or of its nearest ancestor that has one."""
        while path:
            if path in self.lines:
                return self.lines[path]
            cut = max(path.rfind("."), path.rfind("["))
            path = path[:cut] if cut > 0 else ""
        return self.lines.get("")


def _join(path: str, key: object) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


class _Builder:
    def __init__(self, file: str) -> None:
        self.file = file
        self.lines: dict[str, int] = {}
        self.count = 0

    def error(self, path: str, msg: str, node: Any) -> SpecError:
        return SpecError(path, msg, self.file, node.start_mark.line + 1)

    def build(self, node: Any, path: str, depth: int) -> Any:
        from ruamel.yaml.nodes import MappingNode, ScalarNode, SequenceNode

        self.count += 1
        if self.count > MAX_NODES:
            raise self.error(path, f"document has more than {MAX_NODES} nodes (alias expansion?)", node)
        if depth > MAX_DEPTH:
            raise self.error(path, f"document is nested deeper than {MAX_DEPTH} levels", node)
        self.lines.setdefault(path, node.start_mark.line + 1)
        tag = str(node.tag)
        if isinstance(node, MappingNode):
            if tag != _CORE + "map":
                raise self.error(path, f"YAML tag {tag!r} is not allowed", node)
            out: dict[str, Any] = {}
            for knode, vnode in node.value:
                if not isinstance(knode, ScalarNode) or str(knode.tag) == _CORE + "merge":
                    raise self.error(path, "mapping keys must be plain strings (no merge keys)", knode)
                key = self.scalar(knode, path)
                if not isinstance(key, str):
                    raise self.error(path, f"mapping key {key!r} must be a string", knode)
                if key in out:
                    raise self.error(_join(path, key), f"duplicate key {key!r}", knode)
                out[key] = self.build(vnode, _join(path, key), depth + 1)
            return out
        if isinstance(node, SequenceNode):
            if tag != _CORE + "seq":
                raise self.error(path, f"YAML tag {tag!r} is not allowed", node)
            return [self.build(v, _join(path, i), depth + 1) for i, v in enumerate(node.value)]
        return self.scalar(node, path)

    def scalar(self, node: Any, path: str) -> Any:
        tag = str(node.tag)
        text = str(node.value)
        if tag == _CORE + "str":
            return text
        if tag == _CORE + "null":
            return None
        if tag == _CORE + "bool":
            return text.lower() in ("true", "yes", "on")
        if tag == _CORE + "int":
            digits = text.replace("_", "")
            if len(digits) > 30:
                raise self.error(path, f"integer {text[:20]}... is too long", node)
            try:
                return int(digits, 0)
            except ValueError:
                return int(digits.lstrip("+-0") or "0") * (-1 if digits.startswith("-") else 1)
        if tag == _CORE + "float":
            low = text.lower().replace("_", "")
            if low in (".nan", "+.nan", "-.nan"):
                return math.nan
            if low in (".inf", "+.inf"):
                return math.inf
            if low == "-.inf":
                return -math.inf
            if len(low) > 60:
                raise self.error(path, f"number {text[:20]}... is too long", node)
            return float(low)
        raise self.error(path, f"YAML tag {tag!r} is not allowed", node)


def load_yaml(text: str, file: str) -> LoadedYaml:
    """Parse one YAML document into plain data with a line map.

    Raises
    ------
    SpecError
        For malformed YAML, forbidden tags, duplicate keys, oversized or over-deep documents.
    """
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    if len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise SpecError("", f"spec is larger than {MAX_BYTES} bytes", file)
    yaml = YAML(typ="safe", pure=True)
    try:
        root = yaml.compose(text)
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SpecError("", f"malformed YAML: {problem}", file, line) from exc
    except RecursionError as exc:
        raise SpecError("", "malformed YAML: nested too deeply", file) from exc
    if root is None:
        raise SpecError("", "the spec is empty; expected a mapping with 'certgen: 1'", file, 1)
    builder = _Builder(file)
    try:
        data = builder.build(root, "", 0)
    except RecursionError as exc:
        raise SpecError("", "document is nested too deeply", file) from exc
    return LoadedYaml(data=data, lines=builder.lines)
