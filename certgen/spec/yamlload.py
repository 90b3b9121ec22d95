"""YAML to plain Python data, safely, with the line of every node.

We compose the node graph with ruamel.yaml and construct the data ourselves: only the core tags
(map, seq, str, int, float, bool, null) are accepted, duplicate keys are errors, and only YAML 1.2
is read (1.1's sexagesimal numbers, ``yes``/``no`` booleans and leading-zero octals would silently
change values).

Limits are enforced while composing, before the pure-Python scanner has read the whole stream, so
hostile input fails in milliseconds instead of seconds: nesting depth, items per sequence and per
mapping, and the size of the document *after* alias expansion (so alias bombs never expand).
"""

from __future__ import annotations

import functools
import json
import math
import re
from dataclasses import dataclass
from typing import Any

from certgen.errors import SpecError

MAX_BYTES = 2_000_000
#: nodes after alias expansion (a 200 x 200 matrix is 40 201 nodes)
MAX_NODES = 200_000
MAX_DEPTH = 64
#: items of a sequence of mappings (``jumps`` allows 4096)
MAX_ITEMS = 4096
#: items of a sequence of scalars or sequences: matrix rows and columns, expression lists. The spec
#: format allows at most 200 (schema.Matrix, schema.ExprList); tests/test_hostile.py checks they agree.
MAX_ROW = 200
#: keys of one mapping; the widest spec mapping has a dozen, so this only stops hostile documents
MAX_KEYS = 1000

_CORE = "tag:yaml.org,2002:"
_PLAIN_KEY = re.compile(r"[A-Za-z0-9_-]{1,64}")
_DIRECTIVE = re.compile(r"^%YAML[ \t]+(\S*)", re.MULTILINE)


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


def key_text(key: object) -> str:
    """A mapping key as it appears in a YAML path.

    Keys outside ``[A-Za-z0-9_-]`` are shown JSON-quoted in brackets (``["a\\nb"]``), so that a
    hostile key cannot put newlines, terminal escapes or CI workflow commands into a message.
    """
    text = str(key)
    if _PLAIN_KEY.fullmatch(text):
        return text
    short = text if len(text) <= 40 else text[:40] + "..."
    return "[" + json.dumps(short, ensure_ascii=True) + "]"


def join_path(path: str, key: object) -> str:
    """``path`` extended by a sequence index or a mapping key."""
    if isinstance(key, int) and not isinstance(key, bool):
        return f"{path}[{key}]"
    text = key_text(key)
    if text.startswith("["):
        return path + text
    return f"{path}.{text}" if path else text


class _Limit(Exception):
    """A composer limit was hit; load_yaml turns it into a SpecError with the file."""

    def __init__(self, path: str, message: str, line: int | None) -> None:
        super().__init__(message)
        self.path, self.message, self.line = path, message, line


@functools.cache
def _composer_class() -> Any:
    from ruamel.yaml.composer import Composer
    from ruamel.yaml.events import AliasEvent
    from ruamel.yaml.nodes import MappingNode, ScalarNode, SequenceNode

    class _SafeComposer(Composer):
        """ruamel's composer with limits checked as each node starts (see the module docstring)."""

        def __init__(self, loader: Any = None) -> None:
            super().__init__(loader=loader)
            self._paths: list[str] = [""]
            self._sizes: dict[int, int] = {}
            self._nest = 0

        def _line(self) -> int | None:
            mark = getattr(self.parser.peek_event(), "start_mark", None)
            return mark.line + 1 if mark is not None else None

        def compose_node(self, parent: Any, index: Any) -> Any:
            here = self._paths[-1]
            if isinstance(index, int):
                path = join_path(here, index)
                if index >= MAX_ITEMS:
                    raise _Limit(here, f"sequence has more than {MAX_ITEMS} items", self._line())
                if index >= MAX_ROW and isinstance(parent.value[0], (ScalarNode, SequenceNode)):
                    raise _Limit(here, f"has more than {MAX_ROW} entries; matrices and expression lists "
                                       f"have at most {MAX_ROW} rows and columns", self._line())
            elif isinstance(index, ScalarNode):
                path = join_path(here, index.value)
            else:
                path = here
                if isinstance(parent, MappingNode) and len(parent.value) >= MAX_KEYS:
                    raise _Limit(here, f"mapping has more than {MAX_KEYS} keys", self._line())
            if self.parser.check_event(AliasEvent):
                target = self.anchors.get(self.parser.peek_event().anchor)
                if target is not None and id(target) not in self._sizes:
                    raise _Limit(path, "alias refers to a node that contains it (recursive alias)", self._line())
                return super().compose_node(parent, index)
            self._nest += 1
            if self._nest > MAX_DEPTH:
                raise _Limit(path, f"document is nested deeper than {MAX_DEPTH} levels", self._line())
            self._paths.append(path)
            try:
                node = super().compose_node(parent, index)
            finally:
                self._paths.pop()
                self._nest -= 1
            size = 1
            if isinstance(node, SequenceNode):
                size += sum(self._sizes.get(id(v), 1) for v in node.value)
            elif isinstance(node, MappingNode):
                size += sum(self._sizes.get(id(k), 1) + self._sizes.get(id(v), 1) for k, v in node.value)
            if size > MAX_NODES:
                line = node.start_mark.line + 1
                raise _Limit(path, f"document has more than {MAX_NODES} nodes after alias expansion", line)
            self._sizes[id(node)] = size
            return node

    return _SafeComposer


class _Builder:
    def __init__(self, file: str) -> None:
        self.file = file
        self.lines: dict[str, int] = {}
        self.count = 0

    def error(self, path: str, msg: str, node: Any) -> SpecError:
        return SpecError(path, msg, self.file, node.start_mark.line + 1)

    def build(self, node: Any, path: str, depth: int) -> Any:
        from ruamel.yaml.nodes import MappingNode, ScalarNode, SequenceNode

        # The composer bounds these already; kept so that the builder is safe on its own.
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
                    raise self.error(join_path(path, key), f"duplicate key {key_text(key)!r}", knode)
                out[key] = self.build(vnode, join_path(path, key), depth + 1)
            return out
        if isinstance(node, SequenceNode):
            if tag != _CORE + "seq":
                raise self.error(path, f"YAML tag {tag!r} is not allowed", node)
            return [self.build(v, join_path(path, i), depth + 1) for i, v in enumerate(node.value)]
        return self.scalar(node, path)

    def scalar(self, node: Any, path: str) -> Any:
        tag = str(node.tag)
        text = str(node.value)
        if tag == _CORE + "str":
            return text
        if tag == _CORE + "null":
            return None
        if tag == _CORE + "bool":
            return text.lower() == "true"
        if tag == _CORE + "int":
            digits = text.replace("_", "")
            if len(digits) > 30:
                raise self.error(path, f"integer {text[:20]!r}... is too long", node)
            try:
                return int(digits, 0)
            except ValueError:
                pass
            # YAML 1.2 reads a leading zero as decimal (017 is 17); int(..., 0) refuses it.
            if re.fullmatch(r"[-+]?[0-9]+", digits):
                return int(digits, 10)
            raise self.error(path, f"cannot read {text[:20]!r} as an integer", node)
        if tag == _CORE + "float":
            low = text.lower().replace("_", "")
            if low in (".nan", "+.nan", "-.nan"):
                return math.nan
            if low in (".inf", "+.inf"):
                return math.inf
            if low == "-.inf":
                return -math.inf
            if len(low) > 60:
                raise self.error(path, f"number {text[:20]!r}... is too long", node)
            try:
                return float(low)
            except ValueError:
                raise self.error(path, f"cannot read {text[:20]!r} as a number", node) from None
        raise self.error(path, f"YAML tag {tag!r} is not allowed", node)


def load_yaml(text: str, file: str) -> LoadedYaml:
    """Parse one YAML 1.2 document into plain data with a line map.

    Parameters
    ----------
    text:
        The decoded spec text.
    file:
        The file name used in messages.

    Raises
    ------
    SpecError
        For malformed YAML, YAML other than 1.2, forbidden tags, duplicate keys, oversized or
        over-deep documents and alias bombs.
    """
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    if len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise SpecError("", f"spec is larger than {MAX_BYTES} bytes", file)
    for m in _DIRECTIVE.finditer(text):
        if m.group(1) != "1.2":
            raise SpecError("", f"only YAML 1.2 is read; found '%YAML {m.group(1)[:10]}' (remove the directive)",
                            file, text.count("\n", 0, m.start()) + 1)
    yaml = YAML(typ="safe", pure=True)
    yaml.Composer = _composer_class()
    try:
        root = yaml.compose(text)
    except _Limit as exc:
        raise SpecError(exc.path, exc.message, file, exc.line) from None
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
