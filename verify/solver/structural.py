"""Structural checks: facts of the transition graph and of the declarations (no z3).

* ``structure.unreachable``: a state no path of transitions leads to from the
  initial state (an over-approximation of reachability: guards are ignored, so a
  state reported here is certainly unreachable; :mod:`verify.solver.analysis` also proves
  unreachability through guards);
* ``structure.no-final``: a state from which no path leads to a final state;
* ``structure.trap``: a non-final state with no outgoing transition;
* ``structure.unused``: an input, param or register that is declared but never
  read (a register assigned but never read is reported too), and a register whose
  initial value lies outside its declared range.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

from baliza.rules.model import OUTPUTS, Table
from baliza.verify.results import Location, Result, Verdict


def successors(table: Table) -> dict[str, set[str]]:
    """State -> states one transition away."""
    out: dict[str, set[str]] = {s.name: set() for s in table.states}
    for t in table.transitions:
        out[t.source].add(t.target)
    return out


def _reach(succ: Mapping[str, set[str]], start: set[str]) -> set[str]:
    seen = set(start)
    todo = list(start)
    while todo:
        s = todo.pop()
        for n in succ[s]:
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def graph_reachable(table: Table) -> set[str]:
    """States reachable from the initial state in the graph (guards ignored)."""
    return _reach(successors(table), {table.initial.name})


def structural_results(table: Table) -> list[Result]:
    """All structural results (see the module docstring)."""
    t0 = time.perf_counter()
    out: list[Result] = []
    succ = successors(table)
    reach = graph_reachable(table)
    pred: dict[str, set[str]] = {s.name: set() for s in table.states}
    for a, bs in succ.items():
        for b in bs:
            pred[b].add(a)
    finals = {s.name for s in table.states if s.final}
    to_final = _reach(pred, finals)
    for s in table.states:
        loc = Location.of(s.loc)
        if s.name in reach:
            out.append(Result(f"structure.unreachable.{s.name}", "structure.unreachable",
                              Verdict.PROVED, loc,
                              f"state {s.name} has a path of transitions from "
                              f"{table.initial.name}", severity="error"))
        else:
            out.append(Result(f"structure.unreachable.{s.name}", "structure.unreachable",
                              Verdict.VIOLATED, loc,
                              f"state {s.name} is unreachable: no transition path leads to it "
                              f"from the initial state {table.initial.name}", severity="error"))
        if s.name not in to_final:
            out.append(Result(f"structure.no-final.{s.name}", "structure.no-final",
                              Verdict.VIOLATED, loc,
                              f"no path of transitions leads from {s.name} to a final state",
                              severity="error" if s.name in reach else "warning"))
        else:
            out.append(Result(f"structure.no-final.{s.name}", "structure.no-final",
                              Verdict.PROVED, loc,
                              f"a final state can be reached from {s.name}", severity="error"))
        if not s.final and not succ[s.name]:
            out.append(Result(f"structure.trap.{s.name}", "structure.trap", Verdict.VIOLATED,
                              loc, f"state {s.name} is not final and has no outgoing "
                              "transition: the controller would be stuck there",
                              severity="error" if s.name in reach else "warning"))
    out.extend(_unused(table))
    dt = time.perf_counter() - t0
    return [Result(r.id, r.kind, r.verdict, r.location, r.message, r.witness, r.severity,
                   dt / max(1, len(out)), r.details) for r in out]


def _unused(table: Table) -> list[Result]:
    reads: set[str] = set()
    assigned: set[str] = set()
    for s in table.states:
        for o in OUTPUTS:
            reads |= s.outputs[o].names()
    for t in table.transitions:
        reads |= t.guard.names()
        for a in t.assignments:
            reads |= a.expr.names()
            assigned.add(a.register)
    inv_reads: set[str] = set()
    for inv in table.invariants:
        inv_reads |= inv.expr.names()
    for c in table.constants_decl:
        reads |= c.expr.names()
    for cr in table.acceptance:
        reads |= cr.expr.names()
    out: list[Result] = []
    for i in table.inputs:
        used = i.name in reads
        out.append(Result(f"structure.unused.input.{i.name}", "structure.unused",
                          Verdict.PROVED if used else Verdict.VIOLATED, Location.of(i.loc),
                          f"input {i.name} is read" if used else
                          f"input {i.name} is declared but no guard, assignment or output "
                          "reads it", severity="warning"))
    for c in table.constants_decl:
        if c.kind != "param":
            continue
        used = c.name in reads or c.name in inv_reads
        out.append(Result(f"structure.unused.param.{c.name}", "structure.unused",
                          Verdict.PROVED if used else Verdict.VIOLATED, Location.of(c.loc),
                          f"param {c.name} is read" if used else
                          f"param {c.name} is declared but never read", severity="warning"))
    for r in table.registers:
        loc = Location.of(r.loc)
        if r.name not in reads:
            what = "assigned but never read" if r.name in assigned else "never assigned or read"
            if r.name in inv_reads:
                what += " (only an invariant reads it)"
            out.append(Result(f"structure.unused.register.{r.name}", "structure.unused",
                              Verdict.VIOLATED, loc, f"register {r.name} is {what}",
                              severity="warning"))
        elif r.name not in assigned:
            out.append(Result(f"structure.unused.register.{r.name}", "structure.unused",
                              Verdict.VIOLATED, loc,
                              f"register {r.name} is read but never assigned: it is the "
                              f"constant {r.init}", severity="warning"))
        else:
            out.append(Result(f"structure.unused.register.{r.name}", "structure.unused",
                              Verdict.PROVED, loc, f"register {r.name} is assigned and read",
                              severity="warning"))
        if (r.lo is not None and r.init < r.lo) or (r.hi is not None and r.init > r.hi):
            out.append(Result(f"register.init.{r.name}", "register.range", Verdict.VIOLATED,
                              loc, f"register {r.name} starts at {r.init}, outside its "
                              f"declared range [{r.lo}, {r.hi}]", severity="error"))
    return out
