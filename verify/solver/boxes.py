"""Register boxes: per state, an interval enclosing every register value it is entered with.

An abstract interpretation of the table over intervals (the interval backend of
the expression tree, :mod:`rules.interval`, with outward rounding). From the
initial registers in the initial state, every transition fires from the box of
its source state with every input anywhere in its declared range (a missing or
out-of-range reading disables the transitions that read it, so a firing
transition has its readings in range); its guard narrows the registers and the
inputs it compares (:func:`rules.interval.narrow_guard`), and its assignments,
evaluated in order over the narrowed box (each sees the ones before it, as in the
engine), give the registers of the target state. Boxes are joined (hulls) until
nothing changes; a bound that still moves after :data:`WIDEN_AFTER` joins of a
state is widened to infinity, so the iteration ends on every table.

The boxes enclose both the engine's float runs and their real-arithmetic
counterparts (the z3 encoding's semantics): every operation is rounded outward,
and the table's constants are widened by :data:`CONST_REL` (a constant defined by
a transcendental function is enclosed, not equal to its float, in z3). They only
become candidate lemmas of the induction (:func:`box_props`): Houdini keeps those
z3 proves, so a box never decides a verdict on its own.

Example: in ``corrected``, ``d := (d1 + SR1 - W / 2) / 2`` fires under
``SR1 <= d_min + W`` with ``d1 := SF1 - W / 2`` latched under ``SF1 <= d_min + W``,
so ``d`` lies in [-110, 169] mm in every state (0 before the first plan), far inside its
declared range [-130, 3870]; that bound is what shows ``asin(q / (2 * R))``
defined for some edits of the planned radius.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import z3

from baliza.rules.errors import Loc
from baliza.rules.expr import Binary, BoolOp, Call, Compare, Cond, Expr, Unary
from baliza.rules.interval import Bool3, Interval, compile_interval, narrow_guard
from baliza.rules.model import Table
from baliza.verify.solver.numerals import rational
from baliza.verify.solver.properties import Prop
from baliza.verify.solver.transition import Config, Encoder, Tick

#: Joins of a state's box after which a bound that still grows is widened to infinity.
WIDEN_AFTER = 6

#: Widening of each table constant on both sides, relative to max(1, |value|):
#: more than the z3 enclosure of a constant defined by a transcendental function
#: (:data:`verify.solver.lemmas.ENCLOSURE_REL`, on the same scale), so that the
#: boxes also hold for every value z3 may give it.
CONST_REL = 1e-8

#: Box candidates handed to the induction at most (the tightest first is not
#: attempted: states and registers in table order), so that Houdini's cost stays
#: bounded on large tables.
MAX_BOX_PROPS = 64

Box = dict[str, tuple[float, float]]


def _iv(lo: float, hi: float) -> Interval:
    return Interval(np.array([lo], dtype=float), np.array([hi], dtype=float))


def _bounds(v: Interval) -> tuple[float, float]:
    # one lane, or a 0-d value (a constant or a number)
    lo, hi = float(np.ravel(v.lo)[0]), float(np.ravel(v.hi)[0])
    return (-math.inf if math.isnan(lo) else lo, math.inf if math.isnan(hi) else hi)


def _compared(guard: Expr, env: Mapping[str, Interval]) -> dict[str, list[tuple[float, float]]]:
    """For each side of a comparison that must hold for ``guard`` to hold (a conjunct,
    through ``and``), keyed by its text: the bounds the other side puts on it."""
    out: dict[str, list[tuple[float, float]]] = {}
    todo = [guard]
    while todo:
        e = todo.pop()
        if isinstance(e, BoolOp) and e.op == "and":
            todo.extend(e.values)
            continue
        if not isinstance(e, Compare) or e.op in ("==", "!="):
            continue
        lv, _ = compile_interval(e.left)(env)
        rv, _ = compile_interval(e.right)(env)
        if not isinstance(lv, Interval) or not isinstance(rv, Interval):
            continue
        r_lo, r_hi = _bounds(rv)
        l_lo, l_hi = _bounds(lv)
        if e.op in ("<", "<="):   # left <= right
            out.setdefault(str(e.left), []).append((-math.inf, r_hi))
            out.setdefault(str(e.right), []).append((l_lo, math.inf))
        else:                     # left >= right
            out.setdefault(str(e.left), []).append((r_lo, math.inf))
            out.setdefault(str(e.right), []).append((-math.inf, l_hi))
    return out


def _fails(e: Expr, env: Mapping[str, Interval]) -> bool:
    """The engine's evaluation of ``e`` raises at every point of ``env``: a partial
    operation that it always evaluates (not behind the right operand of ``and``/``or``
    or a branch of ``if``) has its argument wholly outside its domain (``asin`` or
    ``acos`` of a value above 1 or below -1, ``sqrt`` of a negative number, a
    division by exactly 0). The intervals enclose the float and the real values, so
    "wholly outside" holds for both."""
    if isinstance(e, Unary):
        return _fails(e.operand, env)
    if isinstance(e, Binary | Compare):
        if _fails(e.left, env) or _fails(e.right, env):
            return True
        if isinstance(e, Binary) and e.op == "/":
            den, _ = compile_interval(e.right)(env)
            return isinstance(den, Interval) and bool(np.all((den.lo == 0.0) & (den.hi == 0.0)))
        return False
    if isinstance(e, BoolOp):
        return _fails(e.values[0], env)
    if isinstance(e, Cond):
        return _fails(e.test, env)
    if isinstance(e, Call):
        if any(_fails(a, env) for a in e.args):
            return True
        if e.func in ("asin", "acos", "sqrt") and len(e.args) == 1:
            a, _ = compile_interval(e.args[0])(env)
            if not isinstance(a, Interval):
                return False
            if e.func == "sqrt":
                return bool(np.all(a.hi < 0.0))
            return bool(np.all((a.lo > 1.0) | (a.hi < -1.0)))
    return False


def never_fire(table: Table, boxes: Mapping[str, Box]) -> set[str]:
    """The transitions that never fire by the boxes: their source state is never
    entered, or over its box (and every reading in range) their guard is surely
    false or surely raises (:func:`_fails`)."""
    try:
        return _never_fire(table, boxes)
    except _GAVE_UP:
        return set()


def _never_fire(table: Table, boxes: Mapping[str, Box]) -> set[str]:
    env0 = _constants(table)
    inputs = _inputs(table)
    out: set[str] = set()
    for t in table.transitions:
        box = boxes.get(t.source)
        if box is None:
            out.add(t.id)
            continue
        with np.errstate(all="ignore"):
            if _never(t.guard, compile_interval(t.guard), _env(env0, inputs, box)):
                out.add(t.id)
    return out


def _never(guard: Expr, fn: Any, env: Mapping[str, Interval]) -> bool:
    """``guard`` (compiled: ``fn``) is surely false over ``env`` (a NaN bound, of
    inf - inf, sets neither flag, so it never counts as false) or surely raises."""
    g, _ = fn(env)
    return (isinstance(g, Bool3) and not bool(np.any(g.may_true))
            and bool(np.all(g.may_false))) or _fails(guard, env)


def _env(consts: Mapping[str, Interval], inputs: Mapping[str, Interval],
         box: Box) -> dict[str, Interval]:
    """The constants, every reading over its range and the registers over ``box``."""
    return {**consts, **inputs, **{r: _iv(*v) for r, v in box.items()}}


def _constants(table: Table) -> dict[str, Interval]:
    consts: dict[str, Interval] = {}
    for k, v in table.constants.items():
        pad = max(1.0, abs(float(v))) * CONST_REL
        consts[k] = _iv(float(np.nextafter(float(v) - pad, -math.inf)),
                        float(np.nextafter(float(v) + pad, math.inf)))
    return consts


def _inputs(table: Table) -> dict[str, Interval]:
    return {i.name: _iv(float(i.lo), float(i.hi)) for i in table.inputs}


def _join(a: Box | None, b: Box) -> Box:
    if a is None:
        return dict(b)
    return {k: (min(a[k][0], b[k][0]), max(a[k][1], b[k][1])) for k in a}


def register_boxes(table: Table) -> dict[str, Box]:
    """Per state entered on some run (by the interval abstraction), the box of the
    registers it is entered with [the registers' units]; states missing from the
    result are never entered.

    The initial state's box also holds the initial registers. Sound for the
    engine's floats and for real arithmetic (see the module docstring).
    """
    with np.errstate(all="ignore"):  # inf - inf and overflows give NaN or inf bounds
        try:
            return _boxes(table)
        except _GAVE_UP:
            # an expression the interval backend cannot enclose: no information (every
            # state entered, every register unbounded), never a wrong "never"
            return _unbounded(table)


#: What the interval evaluation may raise on an expression it cannot enclose.
_GAVE_UP = (ArithmeticError, ValueError, TypeError, NotImplementedError, KeyError, IndexError)


def _unbounded(table: Table) -> dict[str, Box]:
    return {s.name: {r.name: (-math.inf, math.inf) for r in table.registers}
            for s in table.states}


def _boxes(table: Table) -> dict[str, Box]:
    consts = _constants(table)
    inputs = _inputs(table)
    regs = [r.name for r in table.registers]
    names = set(regs) | set(inputs)
    compiled = {t.id: (compile_interval(t.guard),
                       [(a.register, compile_interval(a.expr)) for a in t.assignments])
                for t in table.transitions}
    init = table.initial.name
    boxes: dict[str, Box] = {init: {r: (float(v), float(v))
                                    for r, v in table.initial_registers.items()}}
    joins = dict.fromkeys((s.name for s in table.states), 0)
    todo = [init]
    while todo:
        src = todo.pop(0)
        env = _env(consts, inputs, boxes[src])
        for t in table.outgoing(src):
            guard, assigns = compiled[t.id]
            if _never(t.guard, guard, env):
                continue
            nar = narrow_guard(t.guard, True, env, names)
            fenv = {**env, **nar}
            if any(float(np.ravel(v.lo)[0]) > float(np.ravel(v.hi)[0]) for v in nar.values()):
                continue
            out = {r: _bounds(fenv[r]) for r in regs}
            sides = _compared(t.guard, fenv)
            assigned = {b.register for b in t.assignments}
            for (reg, fn), a in zip(assigns, t.assignments, strict=True):
                # in order: each assignment sees those before it (the engine's order)
                val, _ = fn(fenv)
                lo, hi = _bounds(val) if isinstance(val, Interval) else (-math.inf, math.inf)
                # ``set: {p: odometer - x_gap}`` under ``odometer - x_gap >= p_min``: the
                # same float, so the comparison bounds it (before any register it reads
                # is assigned by this transition)
                if not a.expr.names() & assigned:
                    for b_lo, b_hi in sides.get(str(a.expr), []):
                        lo, hi = max(lo, b_lo), min(hi, b_hi)
                out[reg] = (lo, hi)
                fenv[reg] = _iv(lo, hi)
            old = boxes.get(t.target)
            new = _join(old, out)
            if new == old:
                continue
            joins[t.target] += 1
            if old is not None and joins[t.target] > WIDEN_AFTER:
                new = {k: (-math.inf if new[k][0] < old[k][0] else new[k][0],
                           math.inf if new[k][1] > old[k][1] else new[k][1]) for k in new}
            boxes[t.target] = new
            if t.target not in todo:
                todo.append(t.target)
    return boxes


def _box_prop(state: str, reg: str, lo: float, hi: float, loc: Loc | None) -> Prop:
    def build(enc: Encoder, c: Config, x: Tick, out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        v = c.regs[reg]
        parts = []
        if math.isfinite(lo):
            parts.append(v >= rational(lo, enc.z3ctx))
        if math.isfinite(hi):
            parts.append(v <= rational(hi, enc.z3ctx))
        return z3.Implies(c.state == enc.sid[state], z3.And(*parts, enc.z3ctx))

    return Prop(f"aux.box.{state}.{reg}", "aux", loc,
                f"in {state}: {lo:.17g} <= {reg} <= {hi:.17g}", build, lambda row: None,
                origin="aux")


def box_props(table: Table, boxes: Mapping[str, Box] | None = None) -> list[Prop]:
    """Candidate lemmas ``state == q -> lo <= r <= hi`` from ``boxes`` (by default
    :func:`register_boxes`), for the bounds that are tighter than the register's
    declared range (at most :data:`MAX_BOX_PROPS`, states and registers in table
    order)."""
    if boxes is None:
        boxes = register_boxes(table)
    out: list[Prop] = []
    for st in table.states:
        box = boxes.get(st.name)
        if box is None:
            continue
        for r in table.registers:
            lo, hi = box[r.name]
            dlo = -math.inf if r.lo is None else float(r.lo)
            dhi = math.inf if r.hi is None else float(r.hi)
            lo = lo if lo > dlo else -math.inf
            hi = hi if hi < dhi else math.inf
            if math.isinf(lo) and math.isinf(hi):
                continue
            if len(out) >= MAX_BOX_PROPS:
                return out
            out.append(_box_prop(st.name, r.name, lo, hi, r.loc))
    return out
