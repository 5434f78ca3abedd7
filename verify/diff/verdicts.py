"""The verdicts of ``baliza check`` on both tables, and the ones that changed.

Results pair by id (``guard.overlap.MEASURE.S1.gap-short~S1.gap-found``); a result
whose verdict differs, or that only one table has, is a :class:`VerdictChange`.
The analyses are returned too: their proved properties decide which behaviour
differences are reachable (:mod:`baliza.verify.diff.behaviour`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from baliza.rules.model import Table
from baliza.verify.checks import check_analysis
from baliza.verify.diff.model import VerdictChange
from baliza.verify.results import Result
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.options import Options

#: ``(table, options) -> (results, analysis)``: :func:`baliza.verify.checks.check_analysis`
#: or a memoised stand-in (the tests share analyses between tests).
Checker = Callable[[Table, Options], tuple[list[Result], Analysis]]


def checked(table: Table, options: Options, checker: Checker | None = None
            ) -> tuple[list[Result], Analysis]:
    """The check results of ``table`` and the analysis behind them."""
    return (checker or check_analysis)(table, options)


def verdict_changes(old: Sequence[Result], new: Sequence[Result]) -> list[VerdictChange]:
    """Every result whose verdict changed, was added or was removed (NEW's order,
    then OLD's removed ones)."""
    a = {r.id: r for r in old}
    b = {r.id: r for r in new}
    out: list[VerdictChange] = []
    for r in new:
        was = a.get(r.id)
        if was is not None and was.verdict is r.verdict:
            continue
        out.append(VerdictChange(r.id, r.kind, r.severity,
                                 None if was is None else was.verdict.value, r.verdict.value,
                                 None if was is None else was.location, r.location, r.message))
    for r in old:
        if r.id not in b:
            out.append(VerdictChange(r.id, r.kind, r.severity, r.verdict.value, None,
                                     r.location, None, r.message))
    return out
