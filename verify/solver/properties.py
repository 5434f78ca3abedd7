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

import dataclasses
from collections.abc import Callable, Mapping, Sequence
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
    #: For a latched relation: (transition id, register, state); see :func:`aux_props`.
    latched: tuple[str, str, str] | None = None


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
                p = _rel_prop(f"aux.latched.{t.id}.{a.register}.{qn}", a.loc,
                              a.register, a.expr, qn)
                props.append(dataclasses.replace(p, latched=(t.id, a.register, qn)))
    return props


def latched_by_structure(table: Table, cands: Sequence[Prop]) -> list[Prop]:
    """The latched relations among ``cands`` that hold by the table's structure alone,
    without a solver query (the largest such set: a fixpoint).

    A relation ``r == e`` latched by transition ``t`` (``e`` reads registers only,
    none of them assigned after ``r`` in ``t``, so ``r == e`` right after ``t``
    fires) holds in state ``q`` on every reachable tick when ``q`` is not the
    initial state and every transition into ``q`` is ``t`` itself, or assigns
    neither ``r`` nor a register ``e`` reads and leaves a state where the same
    relation holds; a tick that fires nothing changes no register. The engine's
    semantics make this an induction over ticks; z3 would need nonlinear
    reasoning to see that two copies of ``e`` over equal registers are equal,
    which can cost it minutes."""
    by_id = {t.id: t for t in table.transitions}
    initial = table.initial.name
    held: dict[tuple[str, str, str], Prop] = {p.latched: p for p in cands if p.latched}
    changed = True
    while changed:
        changed = False
        for key in list(held):
            tid, reg, q = key
            t = by_id[tid]
            expr = next(a.expr for a in t.assignments if a.register == reg)
            touched = expr.names() | {reg}
            ok = q != initial
            for u in table.transitions:
                if not ok:
                    break
                if u.target != q or u.id == tid:
                    continue
                ok = not ({a.register for a in u.assignments} & touched) and \
                    (tid, reg, u.source) in held
            if not ok:
                del held[key]
                changed = True
    return [p for p in cands if p.latched in held]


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
    """``in state: reg == expr``, and ``expr`` defined there: the tick that latched
    ``reg`` evaluated ``expr`` on the same registers without failing (its divisors
    were not 0, its square roots' arguments not negative, ...)."""
    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        ctx = enc.ctx
        # the expression's partial operations are collected for this term only, not
        # reported as obligations of a tick
        n_ob, record, ctx._record = len(ctx.obligations), ctx._record, True
        try:
            v = ctx.num(expr, enc.env(c, x), when=z3.BoolVal(True, enc.z3ctx))
            defined = [z3.Implies(o.when, o.ok) for o in ctx.obligations[n_ob:]]
        finally:
            del ctx.obligations[n_ob:]
            ctx._record = record
        return z3.Implies(c.state == enc.sid[state],
                          z3.And(c.regs[reg] == v, *defined, enc.z3ctx))

    return Prop(pid, "aux", loc, f"in {state}: {reg} == {expr} (defined)", build,
                lambda row: None, origin="aux")
