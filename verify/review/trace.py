"""Traceability: the paper's steps, the table elements that cite them, the results about them.

Every state and transition of a table may carry a ``step:`` citation (``"step 2:
SR1 detects ..."``, ``"step 2/3: ..."``, ``"step 4 (corrected): ..."``). The step
numbers are read from the start of that text; an element citing none is listed
under :data:`NO_STEP`. A result is *about* an element when its location lies
within the element's lines in the rule file, or when its id names the element
(``guard.overlap.PLAN.S3.go~S3.refuse`` is about ``PLAN``, ``S3.go`` and
``S3.refuse``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

from baliza.rules.model import Table
from baliza.verify.results import Result, Verdict

#: the label of the row for elements that cite no step
NO_STEP = "no step cited"
#: the label of the row for the results about no state or transition
OTHER = "rest of the table"

_STEP = re.compile(r"^\s*steps?\s+(\d+(?:\s*(?:/|,|-|and|&)\s*\d+)*)", re.IGNORECASE)


def cited_steps(text: str) -> tuple[int, ...]:
    """The step numbers a ``step:`` citation names at its start.

    Examples
    --------
    >>> cited_steps("step 2/3: stopped at I"), cited_steps("steps 3-5"), cited_steps("Eq. 5")
    ((2, 3), (3, 4, 5), ())
    """
    m = _STEP.match(text or "")
    if not m:
        return ()
    out: list[int] = []
    for part in re.split(r"\s*(?:/|,|and|&)\s*", m.group(1)):
        if "-" in part:
            a, b = (int(x) for x in part.split("-", 1))
            out += list(range(min(a, b), max(a, b) + 1)) if b - a < 100 else [a, b]
        elif part.strip():
            out.append(int(part))
    return tuple(sorted(set(out)))


@dataclass(frozen=True)
class Element:
    """A state or a transition of the table, with its lines in the rule file.

    Attributes
    ----------
    kind : {"state", "transition"}
    name : str
        State name or transition id.
    line, end : int
        First and last line of its entry in the rule file (1-based, inclusive).
    step : str
        Its ``step:`` citation, as written.
    steps : tuple of int
        The step numbers cited (:func:`cited_steps`).
    """

    kind: str
    name: str
    line: int
    end: int
    step: str
    steps: tuple[int, ...]


@dataclass
class StepRow:
    """One row of the traceability matrix.

    Attributes
    ----------
    label : str
        ``"step 1"`` ... or :data:`NO_STEP`.
    elements : list of Element
    results : list of int
        Indices into the report's results about any of the elements, in report order.
    """

    label: str
    elements: list[Element] = field(default_factory=list)
    results: list[int] = field(default_factory=list)


def _top_level_lines(lines: Sequence[str]) -> list[int]:
    return [i + 1 for i, s in enumerate(lines)
            if s and not s[0].isspace() and not s.startswith("#")]


def elements(table: Table, lines: Sequence[str]) -> list[Element]:
    """The states and transitions of ``table``, in file order, with their line spans
    in ``lines`` (the rule file's text)."""
    items = [("state", s.name, s.loc.line, s.step) for s in table.states]
    items += [("transition", t.id, t.loc.line, t.step) for t in table.transitions]
    starts = sorted({i[2] for i in items} | set(_top_level_lines(lines)))
    out = []
    for kind, name, line, step in sorted(items, key=lambda i: i[2]):
        later = [s for s in starts if s > line]
        end = (later[0] - 1) if later else len(lines)
        while end > line and (not lines[end - 1].strip()
                              or lines[end - 1].lstrip().startswith("#")):
            end -= 1
        out.append(Element(kind, name, line, max(line, end), step, cited_steps(step)))
    return out


def _names(rid: str, name: str) -> bool:
    return re.search(rf"(^|[.~]){re.escape(name)}($|[.~])", rid) is not None


def about(el: Element, results: Sequence[Result], file: str) -> list[int]:
    """Indices of the results about ``el`` (see the module docstring)."""
    out = []
    for k, r in enumerate(results):
        loc = r.location
        inside = loc is not None and loc.file == file and el.line <= loc.line <= el.end
        if inside or _names(r.id, el.name):
            out.append(k)
    return out


def matrix(table: Table, lines: Sequence[str], results: Sequence[Result]) -> list[StepRow]:
    """The traceability matrix: one row per step cited (in step order), then one for
    the elements citing none and one (:data:`OTHER`) for the results about no state
    or transition (declarations, invariants, acceptance criteria, the table as a
    whole), each only if it is not empty."""
    rows: dict[int, StepRow] = {}
    loose = StepRow(NO_STEP)
    for el in elements(table, lines):
        hits = about(el, results, table.file)
        targets = [rows.setdefault(n, StepRow(f"step {n}")) for n in el.steps] or [loose]
        for row in targets:
            row.elements.append(el)
            row.results += [k for k in hits if k not in row.results]
    out = [rows[n] for n in sorted(rows)]
    for row in out:
        row.results.sort()
    if loose.elements:
        loose.results.sort()
        out.append(loose)
    seen = {k for row in out for k in row.results}
    rest = StepRow(OTHER, results=[k for k in range(len(results)) if k not in seen])
    if rest.results:
        out.append(rest)
    return out


def category(r: Result) -> str:
    """``proved``, ``violated``, ``unknown`` or ``note`` (a violated info result: a fact
    found, never a failure), as the text report marks them."""
    if r.verdict is Verdict.VIOLATED and r.severity == "info":
        return "note"
    return r.verdict.value
