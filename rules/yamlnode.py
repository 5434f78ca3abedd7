"""Stage 1: strict YAML 1.2 text -> a tree of positioned nodes.

Rule files are untrusted. This reader is built on the YAML *event* stream of
``ruamel.yaml`` (pure-Python parser) and never constructs Python objects from
tags, so nothing in a file can run code. It also refuses what a rule table has
no use for and what makes YAML dangerous or ambiguous:

* any explicit tag (``!!python/object``, ``!!str``, ``!custom``);
* anchors and aliases (the "billion laughs" alias bomb);
* duplicate mapping keys (both lines are named);
* more than one document;
* plain scalars that YAML 1.1 and YAML 1.2 read differently: ``yes/no/on/off/y/n``,
  numbers with a leading zero (``010``), base-60 numbers (``12:30``), exponents
  without a dot and sign (``1e3``), and non-finite numbers (``.nan``, ``.inf``).

Plain scalars are resolved by the YAML 1.2 core schema; quoted scalars are
strings.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml import events as ev
from ruamel.yaml.error import MarkedYAMLError, YAMLError

from baliza.rules.errors import Loc, RuleError, YamlError

Scalar = str | int | float | bool | None


@dataclass
class Node:
    """A YAML node and where it starts."""

    loc: Loc


@dataclass
class ScalarNode(Node):
    """A scalar; ``src`` is its source text as written (quotes, block header, line breaks)."""

    value: Scalar
    raw: str
    style: str | None  # None = plain, "'" or '"' quoted, "|" / ">" block
    src: str = ""

    def loc_at(self, offset: int) -> Loc:
        """Where character ``offset`` of the scalar's *value* (``raw``) is in the file.

        Exact for plain, quoted and block scalars over several lines: the
        non-blank characters of the value are matched, in order, against the
        source text (folding, indentation, quotes and escapes skipped).
        """
        return _locate(self, offset)


@dataclass
class SeqNode(Node):
    items: list[Node] = field(default_factory=list)


@dataclass
class MapNode(Node):
    items: list[tuple[ScalarNode, Node]] = field(default_factory=list)

    def get(self, key: str) -> Node | None:
        for k, v in self.items:
            if k.value == key:
                return v
        return None

    def key_node(self, key: str) -> ScalarNode | None:
        for k, _ in self.items:
            if k.value == key:
                return k
        return None


_INT = re.compile(r"[-+]?[0-9]+\Z")
_FLOAT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?\Z")
_FLOAT_BOTH = re.compile(r"[-+]?([0-9]+\.[0-9]*|\.[0-9]+)([eE][-+][0-9]+)?\Z")
_BASE60 = re.compile(r"[-+]?[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?\Z")
_YAML11_TRUE = {"y", "yes", "on"}
_YAML11_BOOL = {form for w in ("y", "n", "yes", "no", "on", "off")
                for form in {w, w.capitalize(), w.upper()}}
# the YAML 1.2 core schema spells these exactly so (``tRUE`` is a string)
_NULL = {"", "~", "null", "Null", "NULL"}
_TRUE = {"true", "True", "TRUE"}
_FALSE = {"false", "False", "FALSE"}
_NONFINITE = re.compile(r"[-+]?\.(inf|nan)\Z", re.IGNORECASE)
_OTHER_BASES = re.compile(r"[-+]?0[oxb][0-9a-fA-F_]+\Z")
#: YAML 1.1 timestamps (``2001-12-14``, ``2001-12-14t21:59:43.10-05:00``): a date in 1.1,
#: a string in 1.2 -- which the expression parser would read as arithmetic
_TIMESTAMP = re.compile(r"[0-9]{4}-[0-9]{1,2}-[0-9]{1,2}([Tt ]|\Z)")
#: YAML 1.1 numbers with '_' separators (``1_000``, ``1_0.5``): a number in 1.1, a string in 1.2
_UNDERSCORE = re.compile(r"[-+]?[0-9][0-9_]*(\.[0-9_]*)?([eE][-+]?[0-9]+)?\Z")
_DIRECTIVE = re.compile(r"%YAML[ \t]+(\S*)")

MAX_NODES = 20_000
MAX_DEPTH = 40


def resolve_plain(raw: str, loc: Loc, *, key: bool = False) -> Scalar:
    """Resolve a plain scalar by the YAML 1.2 core schema, refusing 1.1 traps.

    ``key`` says the scalar is a mapping key (the messages then say how to
    write it as a name).
    """
    if raw in _NULL:
        return None
    if raw in _TRUE or raw in _FALSE:
        return raw in _TRUE
    if raw in _YAML11_BOOL:
        if key:
            raise YamlError(
                f"key '{raw}' is the boolean {str(raw.lower() in _YAML11_TRUE).lower()} in "
                f"YAML 1.1 (a string only in YAML 1.2); quote it ('{raw}': ...) to use it "
                "as a name",
                loc,
            )
        raise YamlError(
            f"'{raw}' is a boolean in YAML 1.1 but a string in YAML 1.2; write true or false, "
            f"or quote it ('{raw}') if you mean the text",
            loc,
        )
    if _NONFINITE.match(raw):
        raise YamlError(f"'{raw}' is not a finite number; rule tables need finite numbers", loc)
    if _TIMESTAMP.match(raw):
        raise YamlError(
            f"'{raw}' is a date (timestamp) in YAML 1.1 and a string in YAML 1.2; write "
            "arithmetic with spaces around '-' (2001 - 12 - 14)",
            loc,
        )
    if "_" in raw and _UNDERSCORE.match(raw):
        raise YamlError(
            f"'{raw}' is the number {raw.replace('_', '')} in YAML 1.1 and a string in "
            f"YAML 1.2; write it without '_' ({raw.replace('_', '')})",
            loc,
        )
    if _OTHER_BASES.match(raw):
        raise YamlError(f"'{raw}': write numbers in decimal", loc)
    if _BASE60.match(raw):
        raise YamlError(
            f"'{raw}' is a base-60 number in YAML 1.1 and a string in YAML 1.2; "
            "quote it if you mean the text, or write the number in decimal",
            loc,
        )
    if _INT.match(raw):
        digits = raw.lstrip("+-")
        if len(digits) > 1 and digits.startswith("0"):
            raise YamlError(
                f"'{raw}' has a leading zero: YAML 1.1 reads it as octal "
                f"({_octal(digits)}), YAML 1.2 as {int(digits)}; write it without the zero",
                loc,
            )
        if len(digits) > 30:
            raise YamlError(f"'{raw}': integer too large", loc)
        return int(raw)
    if _FLOAT.match(raw):
        if not _FLOAT_BOTH.match(raw):
            raise YamlError(
                f"'{raw}' is a string in YAML 1.1 and a number in YAML 1.2; "
                f"write it with a dot and a signed exponent (e.g. {_canon(raw)}) or without "
                "exponent",
                loc,
            )
        value = float(raw)
        if not math.isfinite(value):
            raise YamlError(f"'{raw}' is not a finite number", loc)
        return value
    return raw


def _octal(digits: str) -> str:
    try:
        return str(int(digits, 8))
    except ValueError:
        return "invalid"


def _canon(raw: str) -> str:
    try:
        return f"{float(raw):.1e}".replace("e+0", "e+").replace("e-0", "e-")
    except ValueError:
        return raw


def _locate(node: ScalarNode, offset: int) -> Loc:
    quoted = node.style in ("'", '"')
    fallback = node.loc.shifted(offset + (1 if quoted else 0))
    src, text = node.src, node.raw
    target = offset
    while 0 <= target < len(text) and text[target].isspace():
        target += 1
    if not src or not 0 <= target < len(text):
        return fallback
    if quoted:
        start = 1
    elif node.style in ("|", ">"):
        nl = src.find("\n")
        start = len(src) if nl < 0 else nl + 1
    else:
        start = 0
    j = start
    for k in range(target + 1):
        ch = text[k]
        if ch.isspace():
            continue
        hit = src.find(ch, j)
        if hit < 0:
            return fallback
        j = hit + 1
    found = j - 1
    before = src[:found]
    lines = before.count("\n")
    if lines == 0:
        return node.loc.shifted(found)
    return Loc(node.loc.file, node.loc.line + lines, found - before.rfind("\n"))


def _loc(file: str, mark: Any) -> Loc:
    return Loc(file, int(mark.line) + 1, int(mark.column) + 1)


def parse_yaml(text: str, file: str) -> Node:
    """Parse ``text`` into a node tree; raise :class:`YamlError` on the first problem.

    Parameters
    ----------
    text : str
        The whole file, already decoded.
    file : str
        Name used in locations.

    Examples
    --------
    >>> node = parse_yaml("a: 1\\nb: [x, 2.5]\\n", "t.yaml")
    >>> node.items[1][1].items[1].value
    2.5
    """
    _check_directives(text, file)
    yaml = YAML(typ="safe", pure=True)
    try:
        events = yaml.parse(io.StringIO(text))
        return _build(events, file, text)
    except RuleError:
        raise
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        loc = _loc(file, mark) if mark is not None else Loc(file, 1, 1)
        problem = exc.problem or exc.context or "invalid YAML"
        raise YamlError(f"invalid YAML: {problem}", loc) from None
    except YAMLError as exc:
        raise YamlError(f"invalid YAML: {exc}", Loc(file, 1, 1)) from None
    except RecursionError:
        raise YamlError("YAML nested too deeply", Loc(file, 1, 1)) from None


def _check_directives(text: str, file: str) -> None:
    """Refuse ``%YAML`` directives other than ``%YAML 1.2``: a 1.1 document reads
    some scalars differently, and other versions are not YAML this reader knows."""
    for n, line in enumerate(text.splitlines(), start=1):
        if line.startswith("---") or line.startswith("..."):
            return
        m = _DIRECTIVE.match(line)
        if m and m.group(1) != "1.2":
            version = m.group(1) or "(none)"
            why = ("YAML 1.1 reads booleans, octal, dates and '_' numbers differently"
                   if version == "1.1" else "not a YAML version this reader knows")
            raise YamlError(f"%YAML {version} directive: rule tables are YAML 1.2 ({why}); "
                            "remove the directive or write %YAML 1.2", Loc(file, n, 1))
        if line.strip() and not line.startswith(("%", "#")):
            return


def _build(events: Any, file: str, text: str = "") -> Node:
    """The node tree of a YAML event stream, refusing what rule files may not use."""
    builder = _TreeBuilder(file, text)
    for event in events:
        builder.feed(event)
    return builder.result()


class _TreeBuilder:
    """Stage 1 state: the open collections, their pending keys and the keys seen."""

    def __init__(self, file: str, text: str) -> None:
        self.file, self.text = file, text
        self.stack: list[Node] = []
        self.pending_key: list[ScalarNode | None] = []
        self.seen_keys: list[dict[Any, ScalarNode]] = []
        self.root: Node | None = None
        self.documents = 0
        self.count = 0

    def feed(self, event: Any) -> None:
        if isinstance(event, ev.DocumentStartEvent):
            self.documents += 1
            if self.documents > 1:
                raise YamlError("more than one YAML document; a rule file holds one table",
                                _loc(self.file, event.start_mark))
        elif isinstance(event, ev.AliasEvent):
            raise YamlError(
                f"alias '*{event.anchor}' is not allowed: rule files may not use anchors or "
                "aliases (they can blow a small file up into a huge one)",
                _loc(self.file, event.start_mark))
        elif isinstance(event, (ev.ScalarEvent, ev.SequenceStartEvent, ev.MappingStartEvent)):
            self._node(event)
        elif isinstance(event, (ev.SequenceEndEvent, ev.MappingEndEvent)):
            done = self.stack.pop()
            if isinstance(done, MapNode):
                self.pending_key.pop()
                self.seen_keys.pop()

    def _node(self, event: Any) -> None:
        loc = _loc(self.file, event.start_mark)
        self.count += 1
        if self.count > MAX_NODES:
            raise YamlError(f"document has more than {MAX_NODES} nodes", loc)
        if event.anchor is not None:
            raise YamlError(f"anchor '&{event.anchor}' is not allowed: rule files may not use "
                            "anchors or aliases", loc)
        tag = event.tag
        if tag is not None and not (isinstance(event, ev.ScalarEvent) and tag == "!"):
            shown = tag.replace("tag:yaml.org,2002:", "!!")
            raise YamlError(f"tag '{shown}' is not allowed: rule files use plain YAML values "
                            "only", loc)
        if isinstance(event, ev.ScalarEvent):
            raw = str(event.value)
            is_key = (bool(self.stack) and isinstance(self.stack[-1], MapNode)
                      and self.pending_key[-1] is None)
            value: Scalar = (resolve_plain(raw, loc, key=is_key)
                             if event.style is None and tag is None else raw)
            text = self.text
            src = text[event.start_mark.index:event.end_mark.index] if text else ""
            self._attach(ScalarNode(loc, value, raw, event.style, src))
            return
        if len(self.stack) >= MAX_DEPTH:
            raise YamlError(f"YAML nested deeper than {MAX_DEPTH} levels", loc)
        node: Node = SeqNode(loc) if isinstance(event, ev.SequenceStartEvent) else MapNode(loc)
        self._attach(node)
        self.stack.append(node)
        if isinstance(node, MapNode):
            self.pending_key.append(None)
            self.seen_keys.append({})

    def _attach(self, node: Node) -> None:
        if not self.stack:
            self.root = node
            return
        parent = self.stack[-1]
        if isinstance(parent, SeqNode):
            parent.items.append(node)
            return
        key = self.pending_key[-1]
        if key is not None:
            if isinstance(parent, MapNode):
                parent.items.append((key, node))
            self.pending_key[-1] = None
            return
        if not isinstance(node, ScalarNode):
            raise YamlError("mapping keys must be plain names, not collections", node.loc)
        if not isinstance(node.value, str):
            raise YamlError(f"mapping key {node.raw!r} is not a name; quote it if you mean the "
                            "text", node.loc)
        first = self.seen_keys[-1].get(node.value)
        if first is not None:
            raise YamlError(f"duplicate key '{node.value}' (first defined at line "
                            f"{first.loc.line})", node.loc)
        self.seen_keys[-1][node.value] = node
        self.pending_key[-1] = node

    def result(self) -> Node:
        if self.root is None:
            raise YamlError(
                "empty rule file: expected a mapping with 'table', 'vehicle', 'states', "
                "'transitions', ...", Loc(self.file, 1, 1))
        return self.root


def to_plain(node: Node) -> Any:
    """The node tree as plain Python data (for JSON Schema validation)."""
    if isinstance(node, ScalarNode):
        return node.value
    if isinstance(node, SeqNode):
        return [to_plain(n) for n in node.items]
    assert isinstance(node, MapNode)
    return {k.value: to_plain(v) for k, v in node.items}


def node_at(root: Node, path: list[str | int]) -> Node:
    """The deepest node along ``path`` (mapping keys and sequence indices)."""
    node = root
    for part in path:
        if isinstance(node, MapNode) and isinstance(part, str):
            child = node.get(part)
            if child is None:
                break
            node = child
        elif isinstance(node, SeqNode) and isinstance(part, int) and part < len(node.items):
            node = node.items[part]
        else:
            break
    return node
