"""Liveness: a reachable state that can wait forever, whatever the sensors read.

``liveness.deadlock`` (error)
    A reachable, non-final state whose guards read no input -- only registers and
    constants -- can stay forever: while the machine stays, no register changes,
    so once no guard holds, no future reading can make one hold.

    * ``violated``: a replayed engine trace enters the state and no guard holds
      there (every reading present); the witness is that trace.
    * ``proved``: some guard always holds there (the ``guard.gap`` query over the
      proved over-approximation of the reachable configurations is unsat).
    * ``unknown``: a gap exists in the over-approximation, but no trace within
      the bounded-model-checking depth reaches it.

    States whose guards read an input are not judged here: whether a reading that
    lets them leave ever comes is a property of the world (the closed-loop search
    judges it), and their gaps are reported by ``guard.gap``. States without any
    outgoing transition are ``structure.trap`` and unreachable states are reported
    by ``reach``; neither is repeated here.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

from baliza.rules.model import Table
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.guards import stay_trace


def deadlock_results(table: Table, an: Analysis,
                     guard_results: Mapping[str, Result]) -> list[Result]:
    """One ``liveness.deadlock.STATE`` result per reachable, non-final state whose
    guards read only registers and constants (see the module docstring).

    ``guard_results`` are the results of :func:`~baliza.verify.solver.guards.guard_results`
    by id (their ``guard.gap`` verdicts are reused, not recomputed).
    """
    inputs = {i.name for i in table.inputs}
    out: list[Result] = []
    for st in table.states:
        trs = [t for t in table.transitions if t.source == st.name]
        reach = an.reach.get(st.name)
        if st.final or not trs or reach is None or reach.verdict is not Verdict.VIOLATED:
            continue
        read = set().union(*(t.guard.names() for t in trs))
        if read & inputs:
            continue
        t0 = time.perf_counter()
        rid = f"liveness.deadlock.{st.name}"
        loc = Location.of(st.loc)
        ids = ", ".join(t.id for t in trs)
        what = (f"{st.name} waits on registers only (guards of {ids} read "
                f"{', '.join(sorted(read)) or 'nothing but constants'})")
        gap = guard_results.get(f"guard.gap.{st.name}")
        if gap is not None and gap.verdict is Verdict.PROVED:
            out.append(Result(rid, "liveness.deadlock", Verdict.PROVED, loc,
                              f"{what}, and one of them always holds: {st.name} never waits "
                              "forever", seconds=time.perf_counter() - t0))
            continue
        rows = stay_trace(table, an, st.name)
        if rows is not None:
            regs = rows[-1].get("registers", {})
            shown = ", ".join(f"{k}={v!r}" for k, v in regs.items())
            out.append(Result(
                rid, "liveness.deadlock", Verdict.VIOLATED, loc,
                f"{what}; on this replayed trace none of them holds ({shown}) and no reading "
                f"can change that: {st.name} waits forever (deadlock)",
                witness={"trace": rows}, seconds=time.perf_counter() - t0,
                details={"transitions": [t.id for t in trs]}))
        else:
            out.append(Result(
                rid, "liveness.deadlock", Verdict.UNKNOWN, loc,
                f"{what}; none of them holds somewhere in the over-approximated domain, but no "
                f"trace within {an.options.depth} ticks reaches such a point",
                seconds=time.perf_counter() - t0))
    return out
