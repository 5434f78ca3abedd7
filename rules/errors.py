"""One error family for everything a rule file can get wrong.

Every error names the element (its dotted path, e.g. ``transitions[2].when``)
and its location in the file, and formats as ``FILE:LINE:COL: error: ...`` so
editors and CI logs can jump to it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True, order=True)
class Loc:
    """A position in a rule file (1-based line and column)."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"

    def shifted(self, dcol: int) -> Loc:
        """The same line, ``dcol`` columns to the right."""
        return Loc(self.file, self.line, self.col + dcol)


class RuleError(Exception):
    """A problem with a rule table, at a location.

    Parameters
    ----------
    message : str
        What is wrong and what was expected.
    loc : Loc or None
        Where; ``None`` only for problems of the file as a whole that have no line.
    path : str
        Dotted path of the element (``states.SEARCH.speed``); empty for the document.
    """

    kind = "error"

    def __init__(self, message: str, loc: Loc | None = None, path: str = "") -> None:
        super().__init__(message)
        self.message = message
        self.loc = loc
        self.path = path

    def __str__(self) -> str:
        where = str(self.loc) if self.loc else "<unknown>"
        what = f"{self.path}: {self.message}" if self.path else self.message
        return f"{where}: error: {what}"

    def sort_key(self) -> tuple[str, int, int, str]:
        if self.loc is None:
            return ("", 0, 0, self.message)
        return (self.loc.file, self.loc.line, self.loc.col, self.message)


class FileError(RuleError):
    """The file cannot be read as text (missing, directory, binary, too large)."""


class YamlError(RuleError):
    """The text is not acceptable YAML (syntax, tags, aliases, duplicate keys, traps)."""


class SchemaError(RuleError):
    """The document does not have the shape of a rule table."""


class ExprError(RuleError):
    """An expression is malformed, not allowed, ill-typed or names something unknown."""


class SemanticError(RuleError):
    """The table is well-formed but inconsistent (unknown states, two initial states, ...)."""


class RuleErrors(Exception):
    """Several :class:`RuleError` at once: loading reports every problem it finds."""

    def __init__(self, errors: Sequence[RuleError]) -> None:
        self.errors = sorted(errors, key=RuleError.sort_key)
        super().__init__("\n".join(str(e) for e in self.errors))


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """A ``" (did you mean 'x'?)"`` suffix, or ``""`` when nothing is close.

    Case is ignored when comparing (``r_MIN`` -> ``R_min``), and the word itself
    is never suggested.

    >>> did_you_mean("SF4", ["SF1", "SR1", "heading"])
    " (did you mean 'SF1'?)"
    >>> did_you_mean("parked", ["SEARCH", "PARKED"])
    " (did you mean 'PARKED'?)"
    """
    lowered: dict[str, str] = {}
    for c in candidates:
        if c != word:
            lowered.setdefault(c.lower(), c)
    key = word.lower()
    if key in lowered:
        return f" (did you mean '{lowered[key]}'?)"
    close = difflib.get_close_matches(key, list(lowered), n=1, cutoff=0.6)
    return f" (did you mean '{lowered[close[0]]}'?)" if close else ""
