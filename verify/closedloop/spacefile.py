"""Reading a search space from a file (``.json`` or YAML) or from plain data.

:func:`load_space` reads a space file, refusing what the parsers cannot take
(oversized files, nesting deeper than :data:`MAX_DEPTH`, numbers longer than
:data:`MAX_NUMBER_CHARS` digits, duplicate keys) with the file's line and column;
:func:`space_from_data` builds the
:class:`~baliza.verify.closedloop.space.SearchSpace` of the plain data (a preset
plus overrides) and places each problem in the file through a :data:`Locator`.
Re-exported from :mod:`.space`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from baliza.rules.errors import RuleError
from baliza.rules.model import Table
from baliza.verify.closedloop.dimensions import SpaceError

if TYPE_CHECKING:
    from baliza.verify.closedloop.space import SearchSpace


#: Largest space file read [bytes].
MAX_BYTES = 1_000_000
#: Deepest nesting of lists and maps in a JSON space file (YAML: ``rules.yamlnode``).
MAX_DEPTH = 40
#: Longest number literal in a JSON space file [characters].
MAX_NUMBER_CHARS = 400


Locator = Callable[[tuple[str | int, ...]], tuple[int, int] | None]


def space_from_data(data: Any, table: Table, source: str = "<space>",
                    locate: Locator | None = None) -> SearchSpace:
    """A space from plain data: an optional ``preset`` plus dimension overrides.

    ``locate`` maps the path of a problem (:attr:`SpaceError.path`) to its
    ``(line, col)`` in the file, so messages read ``FILE:LINE:COL: ...``.
    """
    # local import: .space imports this module (to re-export load_space and
    # space_from_data), so this one cannot import .space at its top
    from baliza.verify.closedloop.space import preset_space

    try:
        if not isinstance(data, dict):
            raise SpaceError(f"{source}: a space file must be a mapping of dimension: range")
        preset = data.get("preset", "paper")
        if not isinstance(preset, str):
            raise SpaceError(f"{source}: preset must be a name", ("preset",))
        try:
            base = preset_space(preset, table)
        except SpaceError as exc:
            raise SpaceError(str(exc), ("preset",)) from None
        try:
            return base.with_ranges(data, table, source)
        except SpaceError:
            raise
        except (TypeError, ValueError) as exc:
            raise SpaceError(f"{source}: {exc}") from None
    except SpaceError as exc:
        raise _located(exc, source, locate) from None


def _located(exc: SpaceError, source: str, locate: Locator | None) -> SpaceError:
    """``exc`` with ``source:line:col: `` in front (``source: `` when the line is unknown)."""
    msg = str(exc)
    prefix = f"{source}: "
    if msg.startswith(prefix):
        msg = msg[len(prefix):]
    where = locate(exc.path) if (locate is not None and exc.path) else None
    if where is None:
        return SpaceError(f"{source}: {msg}", exc.path)
    return SpaceError(f"{source}:{where[0]}:{where[1]}: {msg}", exc.path)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise SpaceError(f"duplicate key {k!r}")
        out[k] = v
    return out


_JSON_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]|\d{' + str(MAX_NUMBER_CHARS + 1) + ",}")


def _clip_digits(msg: str) -> str:
    """``msg`` with runs of more than 40 digits cut (a 5000-digit number echoed back)."""
    return re.sub(r"\d{41,}", lambda m: f"{m.group()[:20]}...({len(m.group())} digits)", msg)


def _line_col(text: str, offset: int) -> tuple[int, int]:
    return text.count("\n", 0, offset) + 1, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _json_prescan(text: str, source: str) -> None:
    """Refuse what ``json.loads`` cannot take (too deep: RecursionError; a huge integer:
    ValueError), with the position."""
    depth = 0
    for m in _JSON_TOKEN.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                line, col = _line_col(text, m.start())
                raise SpaceError(f"{source}:{line}:{col}: lists and maps nested more than "
                                 f"{MAX_DEPTH} deep")
        elif tok in "]}":
            depth -= 1
        elif tok[0].isdigit():
            line, col = _line_col(text, m.start())
            raise SpaceError(f"{source}:{line}:{col}: a number of more than "
                             f"{MAX_NUMBER_CHARS} digits is too long")


def _json_locator(text: str) -> Locator:
    """``path -> (line, col)`` of the value at ``path`` in JSON ``text`` (valid JSON)."""
    decoder = json.JSONDecoder()
    ws = re.compile(r"[ \t\n\r]*")

    def skip(i: int) -> int:
        m = ws.match(text, i)
        return m.end() if m else i

    def locate(path: tuple[str | int, ...]) -> tuple[int, int] | None:
        i = skip(0)
        try:
            for part in path:
                ch = text[i]
                if ch == "{" and isinstance(part, str):
                    i = skip(i + 1)
                    while text[i] != "}":
                        key, j = decoder.raw_decode(text, i)
                        j = skip(skip(j) + 1)  # past ':'
                        if key == part:
                            i = j
                            break
                        _, j = decoder.raw_decode(text, j)
                        j = skip(j)
                        i = skip(j + 1) if text[j] == "," else j
                    else:
                        break
                elif ch == "[" and isinstance(part, int):
                    i = skip(i + 1)
                    for _ in range(part):
                        if text[i] == "]":
                            break
                        _, j = decoder.raw_decode(text, i)
                        j = skip(j)
                        i = skip(j + 1) if text[j] == "," else j
                else:
                    break
        except (IndexError, ValueError, RecursionError):
            return None
        return _line_col(text, i)

    return locate


def load_space(path: str | Path, table: Table) -> SearchSpace:
    """Read a space file (``.json`` or YAML 1.2; duplicate keys rejected).

    Problems are reported as ``FILE:LINE:COL: ...`` where the file has a line for
    them: syntax, nesting deeper than :data:`MAX_DEPTH`, numbers too long or not
    finite (``.inf``, ``NaN``, ``1e999``), unknown dimensions, bad ranges.

    Raises
    ------
    SpaceError
        Unreadable or oversized file, bad syntax, duplicate keys, unknown dimensions,
        bad ranges.
    """
    p = Path(path)
    try:
        if p.stat().st_size > MAX_BYTES:
            raise SpaceError(f"{path}: file larger than {MAX_BYTES:,} bytes")
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpaceError(f"{path}: cannot read: {exc}") from None
    locate: Locator
    if p.suffix.lower() == ".json":
        _json_prescan(text, str(path))
        try:
            data = json.loads(text, object_pairs_hook=_no_duplicates)
        except SpaceError as exc:
            raise SpaceError(f"{path}: {exc}") from None
        except json.JSONDecodeError as exc:
            raise SpaceError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") \
                from None
        except (ValueError, RecursionError) as exc:  # pragma: no cover - the prescan
            raise SpaceError(f"{path}: invalid JSON: {exc}") from None
        locate = _json_locator(text)
    else:
        from baliza.rules.yamlnode import node_at, parse_yaml, to_plain

        try:
            root = parse_yaml(text, str(path))
            data = to_plain(root)
        except RuleError as exc:
            loc = f"{exc.loc}" if exc.loc is not None else str(path)
            raise SpaceError(f"{loc}: {_clip_digits(exc.message)}") from None

        def locate(part: tuple[str | int, ...]) -> tuple[int, int] | None:
            loc = node_at(root, list(part)).loc
            return loc.line, loc.col

    return space_from_data(data, table, str(path), locate)



__all__ = ["MAX_BYTES", "MAX_DEPTH", "MAX_NUMBER_CHARS", "Locator", "load_space",
           "space_from_data"]
