"""Properties of post-tick configurations: what the analysis proves or refutes.

A :class:`Prop` is a predicate of a post-tick configuration ``(c_{k+1}, x_k,
o_{k+1})`` (:mod:`verify.solver.transition`), both as a z3 term of an
:class:`~verify.solver.transition.Encoder` and as a float check of a replayed
engine row. The table's own properties are its ``always`` invariants
(:func:`invariant_prop`) and declared register ranges (:func:`range_prop`);
:func:`state_absent_prop` states that a state is never entered, and
:func:`aux_props` gives candidate lemmas that only help the induction.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import z3

from baliza.rules.errors import Loc
from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.expr import Expr
from baliza.rules.model import Table
from baliza.verify.solver.transition import Config, Encoder, Tick


@dataclass
class Prop:
    """A property of post-tick configurations.

    ``build(enc, c, x, out)`` gives the z3 term; ``holds(step, table)`` evaluates it
    on a replayed engine step (floats).
    """

    id: str
    kind: str
    loc: Loc | None
    description: str
    build: Callable[[Encoder, Config, Tick, Mapping[str, z3.ArithRef]], z3.BoolRef]
    holds: Callable[[Mapping[str, Any]], bool | None]
    origin: str = "table"   # "table" (reported) or "aux" (candidate lemma)


def invariant_prop(table: Table, inv: Any) -> Prop:
    fn = compile_scalar(inv.expr)
    states = inv.states

    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        return enc.prop(inv.expr, states, c, x, out)

    def holds(row: Mapping[str, Any]) -> bool | None:
        if states is not None and row["state"] not in states:
            return True
        env = {**table.constants, **row["registers"], **row["inputs"], **row["outputs"]}
        try:
            return bool(fn(env))
        except EvalError:
            return None

    where = f" in {', '.join(states)}" if states else ""
    return Prop(f"invariant.{inv.id}", "invariant", inv.loc, f"always {inv.expr}{where}",
                build, holds)


def range_prop(table: Table, reg: Any) -> Prop:
    lo, hi = reg.lo, reg.hi

    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        v = c.regs[reg.name]
        parts = []
        if lo is not None:
            parts.append(v >= enc.real(lo))
        if hi is not None:
            parts.append(v <= enc.real(hi))
        return z3.And(*parts, enc.z3ctx)

    def holds(row: Mapping[str, Any]) -> bool | None:
        v = row["registers"][reg.name]
        return (lo is None or v >= lo) and (hi is None or v <= hi)

    return Prop(f"register.range.{reg.name}", "register.range", reg.loc,
                f"{reg.name} in [{lo}, {hi}]", build, holds)


def state_absent_prop(table: Table, state: str) -> Prop:
    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        return c.state != enc.sid[state]

    def holds(row: Mapping[str, Any]) -> bool | None:
        return row["state"] != state

    return Prop(f"reach.{state}", "reach.state", table.state(state).loc,
                f"never in {state}", build, holds, origin="aux")


def aux_props(table: Table) -> list[Prop]:
    """Candidate lemmas for the induction (kept only if jointly inductive).

    * entry guards: in state ``q``, one of the register-only guards of the
      transitions into ``q`` still holds (when no incoming transition assigns what
      its guard reads);
    * latched relations: after ``r := e`` (``e`` reads registers only), ``r == e``
      holds in the states reachable without leaving the relation's states.
    """
    from baliza.verify.solver.structural import successors

    input_names = {i.name for i in table.inputs}
    reg_names = {r.name for r in table.registers}
    props: list[Prop] = []
    for q in table.states:
        incoming = [t for t in table.transitions if t.target == q.name]
        if not incoming or q.initial:
            continue
        ok = all(not (t.guard.names() & input_names)
                 and not (t.guard.names() & {a.register for a in t.assignments})
                 and t.guard.names() & reg_names for t in incoming)
        if ok:
            props.append(_expr_prop(f"aux.entry.{q.name}", q.loc,
                                    [t.guard for t in incoming], q.name))
    succ = successors(table)
    for t in table.transitions:
        assigned_later: set[str] = set()
        for i, a in enumerate(t.assignments):
            later = {b.register for b in t.assignments[i + 1:]}
            reads = a.expr.names()
            assigned_later |= later
            if reads & input_names or reads & later or a.register in reads:
                continue
            if not reads & reg_names:
                continue
            closure = _closure(succ, t.target)
            for qn in sorted(closure):
                props.append(_rel_prop(f"aux.latched.{t.id}.{a.register}.{qn}", a.loc,
                                       a.register, a.expr, qn))
    return props


def _closure(succ: Mapping[str, set[str]], start: str) -> set[str]:
    seen = {start}
    todo = [start]
    while todo:
        s = todo.pop()
        for n in succ.get(s, set()):
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def _expr_prop(pid: str, loc: Loc, guards: list[Expr], state: str) -> Prop:
    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        record, enc.ctx._record = enc.ctx._record, False
        try:
            gs = [enc.ctx.bool(g, enc.env(c, x)) for g in guards]
        finally:
            enc.ctx._record = record
        return z3.Implies(c.state == enc.sid[state], z3.Or(*gs, enc.z3ctx))

    return Prop(pid, "aux", loc, f"in {state}: " + " or ".join(str(g) for g in guards),
                build, lambda row: None, origin="aux")


def _rel_prop(pid: str, loc: Loc, reg: str, expr: Expr, state: str) -> Prop:
    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        record, enc.ctx._record = enc.ctx._record, False
        try:
            v = enc.ctx.num(expr, enc.env(c, x))
        finally:
            enc.ctx._record = record
        return z3.Implies(c.state == enc.sid[state], c.regs[reg] == v)

    return Prop(pid, "aux", loc, f"in {state}: {reg} == {expr}", build, lambda row: None,
                origin="aux")
