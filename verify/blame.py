"""Blame: which table lines a result involves, and which results follow from others.

Run once over all results of a check (:func:`baliza.verify.checks.check_results`),
after every verdict is decided; it never changes a verdict.

* **Related locations.** A witness trace (``witness["trace"]``, rows of the
  reference engine) or a closed-loop run (``witness["rules_fired"]``) names the
  transitions it fires; each becomes a :class:`~baliza.verify.results.Related`
  location, in firing order, so that an edit of a transition's ``to:`` or ``set:``
  is found on the edited line even when the result is about an invariant.
* **Follow-on results.** The guards of a state proved unreachable (``reach.X``
  violated: it is never entered) are dead because the state is, not because of
  the guards: such ``guard.dead`` and ``guard.vacuous`` results keep their verdict but get
  severity ``info``, ``cause = "reach.X"`` and the state's location; ``reach.X``
  itself follows from ``structure.unreachable.X`` when no transition path leads
  to X at all.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from baliza.rules.model import Table
from baliza.verify.results import Location, Related, Result, Verdict

#: kinds of results about a transition that only follow from its source state
#: being unreachable
FOLLOW_ON_KINDS = ("guard.dead", "guard.vacuous")


def trace_steps(table: Table, rows: Iterable[Mapping[str, Any]]) -> tuple[Related, ...]:
    """The transitions fired by the rows of a replayed trace, in order.

    Examples
    --------
    >>> from baliza.rules import load
    >>> t = load("paper")
    >>> [r.message for r in trace_steps(t, [{"step": 0, "source": "SEARCH",
    ...     "state": "MEASURE", "transition": "S1.gap-start"}])]
    ['tick 0: S1.gap-start fires, SEARCH -> MEASURE']
    """
    by_id = {t.id: t for t in table.transitions}
    out = []
    for row in rows:
        t = by_id.get(row.get("transition") or "")
        if t is not None:
            out.append(Related(Location.of(t.loc), f"tick {row['step']}: {t.id} fires, "
                               f"{row.get('source', t.source)} -> {row['state']}", step=True))
    return tuple(out)


def fired_steps(table: Table, fired: Sequence[Mapping[str, Any]]) -> tuple[Related, ...]:
    """The transitions of a closed-loop run (``rules_fired``: ``t`` [s], ``rule``,
    ``from``, ``to``), in order."""
    by_id = {t.id: t for t in table.transitions}
    out = []
    for f in fired:
        t = by_id.get(str(f.get("rule")))
        if t is not None:
            out.append(Related(Location.of(t.loc), f"t = {float(f['t']):.2f} s: {t.id} "
                               f"fires, {f['from']} -> {f['to']}", step=True))
    return tuple(out)


def blame(table: Table, results: Sequence[Result]) -> list[Result]:
    """``results`` with related locations and causes filled in (see the module
    docstring); same order, same verdicts."""
    by_id = {r.id: r for r in results}
    src = {t.id: t.source for t in table.transitions}
    state_loc = {s.name: Location.of(s.loc) for s in table.states}
    out: list[Result] = []
    for r in results:
        changes: dict[str, Any] = {}
        w = r.witness or {}
        if not r.related and r.verdict is not Verdict.PROVED:
            steps: tuple[Related, ...] = ()
            if isinstance(w.get("trace"), list):
                steps = trace_steps(table, w["trace"])
            elif isinstance(w.get("rules_fired"), list):
                steps = fired_steps(table, w["rules_fired"])
            if steps:
                changes["related"] = steps
        cause = _cause(r, by_id, src)
        if cause is not None:
            what = by_id[cause]
            state = cause.split(".", 1)[1]
            changes.update(cause=cause, severity="info",
                           location=state_loc.get(state, r.location),
                           message=f"{r.message} -- follows from {cause}: {what.message}")
        out.append(dataclasses.replace(r, **changes) if changes else r)
    return out


def _cause(r: Result, by_id: Mapping[str, Result], src: Mapping[str, str]) -> str | None:
    if r.verdict is not Verdict.VIOLATED:
        return None
    if r.kind in FOLLOW_ON_KINDS:
        tid = r.id[len(r.kind) + 1:]
        state = src.get(tid)
        reach = by_id.get(f"reach.{state}") if state else None
        # reach.X violated: X is never entered (proved)
        if reach is not None and reach.verdict is Verdict.VIOLATED and reach.kind == "reach.state":
            return reach.id
    if r.kind == "reach.state":
        struct = by_id.get(f"structure.unreachable.{r.id.split('.', 1)[1]}")
        if struct is not None and struct.verdict is Verdict.VIOLATED:
            return struct.id
    return None
