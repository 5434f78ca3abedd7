"""Behaviour over time: the table as an extended state machine in z3.

The encoding follows :mod:`fsm.engine` exactly. A *configuration* ``c_k`` is the
state and the registers after ``k`` ticks (``c_0`` is the initial state with the
initial registers). Tick ``k`` reads the inputs ``x_k`` and goes ``c_k -> c_{k+1}``:

1. the transitions of the current state are tried in file order; transition
   ``i`` is *enabled* iff none of the inputs its guard or assignments read is
   missing and its guard holds; the first enabled one fires, else the machine
   stays;
2. the fired transition's assignments run in order, each seeing the values
   before it;
3. the outputs ``o_{k+1}`` are the expressions of the state of ``c_{k+1}`` on
   the new registers (and the tick's inputs).

A tick on which a partial operation that the engine evaluates is undefined
raises in the engine; such a tick has no successor here either (the "defined"
constraint of the tick), and :mod:`verify.partial` reports it.

Properties (``always`` invariants, register ranges, ...) are predicates of a
*post-tick* configuration ``(c_{k+1}, x_k, o_{k+1})``, ``k >= 0``: they are what
the engine shows after every tick.

Missing readings and the input domains
--------------------------------------
The engine treats a NaN or out-of-range reading as *no reading*: it disables
exactly the transitions that read that input (and a state output reading it
raises). Note that this is **not** only an extra "stay": a missing reading can
disable a higher-priority transition and let a later one fire. With
``Options.missing=True`` (the default) this is modelled exactly: every input of
every tick is either a value in its declared ``[lo, hi]`` or *missing* (a free
Boolean), so the symbolic inputs cover every reading the engine can receive,
and every safety verdict (invariant proved, partial operation impossible, state
unreachable) covers traces with arbitrary dropouts. With ``missing=False`` only
traces whose readings are all present are covered; that is sound for a state
exactly when every transition reading an input can also be made false by some
present reading with the same effect -- we do not rely on it and only offer the
option to get shorter witnesses.

Environment assumptions (off by default, :class:`Options`):

* ``max_step``: ``|x_{k+1} - x_k| <= max_step`` for the inputs that declare it,
  when both readings are present (a missing reading breaks the chain, so the
  assumption never excludes a dropout);
* ``odometer``: the named input moves with the sign of the commanded speed
  (``speed > 0`` -> it does not decrease, ``< 0`` -> it does not increase,
  ``== 0`` -> it stays) -- the encoder counts the signed distance driven.

Verdicts obtained under an assumption say so in their message. Real arithmetic
is used throughout (constants are the engine's floats, except those defined by
transcendental functions, which are enclosed); witnesses are always replayed on
:class:`fsm.engine.TableController` in floats before being reported.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import z3

from baliza.rules.errors import Loc
from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.expr import Expr
from baliza.rules.model import OUTPUTS, Table
from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_RLIMIT
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.encode import (
    Ctx,
    Obligation,
    budget_solver,
    model_value,
    unknown_reason,
)


@dataclass(frozen=True)
class Options:
    """Knobs of the z3 checks.

    Attributes
    ----------
    depth : int
        Bound of the bounded model checking (ticks).
    induction : int
        Largest ``k`` tried for k-induction.
    rlimit : int
        Budget of one solver query in z3 resource units: deterministic (the same
        verdicts whatever the machine load). 0 means no resource limit.
    timeout : float
        Wall-clock backstop of one solver query [s]; an answer cut by it is an
        ``unknown`` whose reason says it is machine-dependent.
    missing : bool
        Model missing readings (exact engine semantics; see the module docstring).
    max_step : bool
        Assume the declared ``max_step`` of inputs between consecutive ticks.
    odometer : str or None
        Input that moves with the sign of the commanded speed (an assumption).
    """

    depth: int = 10
    induction: int = 3
    rlimit: int = DEFAULT_RLIMIT
    timeout: float = DEFAULT_BACKSTOP
    missing: bool = True
    max_step: bool = False
    odometer: str | None = None

    @property
    def assumptions(self) -> list[str]:
        out = []
        if self.max_step:
            out.append("inputs change by at most their max_step per tick")
        if self.odometer:
            out.append(f"{self.odometer} moves with the sign of the commanded speed")
        if not self.missing:
            out.append("no reading is ever missing")
        return out


@dataclass
class Config:
    """A symbolic configuration: state index and registers."""

    state: z3.ArithRef
    regs: dict[str, z3.ArithRef]


@dataclass
class Tick:
    """Symbolic inputs of one tick."""

    values: dict[str, z3.ArithRef]
    miss: dict[str, z3.BoolRef]


@dataclass
class StepObligation:
    """A partial-operation obligation of one tick, with the table element it belongs to."""

    element: str
    state: str
    ob: Obligation


@dataclass
class Step:
    """The encoding of one tick ``c -> c2``."""

    relation: list[z3.BoolRef]
    defined: z3.BoolRef
    fired: z3.ArithRef
    outputs: dict[str, z3.ArithRef]
    obligations: list[StepObligation]


class Encoder:
    """Symbolic semantics of one table (shared by all checks of a run)."""

    def __init__(self, table: Table, options: Options | None = None, prefix: str = "") -> None:
        self.table = table
        self.options = options or Options()
        self.ctx = Ctx(table, prefix)
        self.prefix = prefix
        self.states = [s.name for s in table.states]
        self.sid = {n: i for i, n in enumerate(self.states)}
        self.tid = {t.id: i for i, t in enumerate(table.transitions)}
        input_names = {i.name for i in table.inputs}
        self.reads = {
            t.id: frozenset((t.guard.names() | {n for a in t.assignments for n in a.expr.names()})
                            & input_names)
            for t in table.transitions
        }
        self.out_reads = {
            s.name: frozenset(n for o in OUTPUTS for n in s.outputs[o].names()) & input_names
            for s in table.states
        }

    # -- variables -----------------------------------------------------------------

    def config(self, tag: str) -> Config:
        p = self.prefix
        return Config(z3.Int(f"{p}state@{tag}"),
                      {r.name: z3.Real(f"{p}{r.name}@{tag}") for r in self.table.registers})

    def tick(self, tag: str) -> Tick:
        p = self.prefix
        return Tick({i.name: z3.Real(f"{p}{i.name}@{tag}") for i in self.table.inputs},
                    {i.name: z3.Bool(f"{p}miss.{i.name}@{tag}") for i in self.table.inputs})

    def initial(self, c: Config) -> z3.BoolRef:
        t = self.table
        return z3.And(c.state == self.sid[t.initial.name],
                      *[c.regs[r.name] == _real(r.init) for r in t.registers])

    def in_domain(self, x: Tick) -> z3.BoolRef:
        parts: list[z3.BoolRef] = []
        for i in self.table.inputs:
            v = x.values[i.name]
            parts.append(z3.And(v >= _real(i.lo), v <= _real(i.hi)))
            if not self.options.missing:
                parts.append(z3.Not(x.miss[i.name]))
        return z3.And(*parts)

    def state_range(self, c: Config) -> z3.BoolRef:
        return z3.And(c.state >= 0, c.state < len(self.states))

    def env(self, c: Config, x: Tick) -> dict[str, z3.ArithRef]:
        return {**c.regs, **x.values}

    def present(self, names: frozenset[str], x: Tick) -> z3.BoolRef:
        return z3.And(*[z3.Not(x.miss[n]) for n in sorted(names)]) if names else z3.BoolVal(True)

    # -- one tick ------------------------------------------------------------------

    def outputs(self, c: Config, x: Tick) -> tuple[dict[str, z3.ArithRef], list[StepObligation]]:
        """Outputs of configuration ``c`` (entered on a tick with inputs ``x``)."""
        obs: list[StepObligation] = []
        env = self.env(c, x)
        outs: dict[str, z3.ArithRef] = {}
        for o in OUTPUTS:
            term: z3.ArithRef = z3.RealVal(0)
            for s in reversed(self.table.states):
                at = c.state == self.sid[s.name]
                n0 = len(self.ctx.obligations)
                val = self.ctx.num(s.outputs[o], env, at)
                obs += [StepObligation(f"state {s.name} {o}", s.name, ob)
                        for ob in self.ctx.obligations[n0:]]
                reads = self.out_reads[s.name]
                if reads and o == OUTPUTS[0]:
                    ok = self.present(reads, x)
                    obs.append(StepObligation(f"state {s.name}", s.name,
                                              Obligation("missing reading", at, ok,
                                                         s.outputs[o])))
                term = val if s is self.table.states[-1] else z3.If(at, val, term)
            outs[o] = term
        return outs, obs

    def step(self, c: Config, x: Tick, c2: Config) -> Step:
        """The tick relation ``c --x--> c2`` (without its "defined" constraint asserted)."""
        t = self.table
        rel: list[z3.BoolRef] = [self.in_domain(x)]
        obs: list[StepObligation] = []
        fired = z3.Int(f"{self.prefix}fired@{_name_of(c2.state)}")
        for s in t.states:
            at = c.state == self.sid[s.name]
            env = self.env(c, x)
            earlier: list[z3.BoolRef] = []
            nxt_state: z3.ArithRef = z3.IntVal(self.sid[s.name])
            nxt_regs: dict[str, z3.ArithRef] = dict(c.regs)
            nxt_fired: z3.ArithRef = z3.IntVal(-1)
            branches: list[tuple[z3.BoolRef, int, int, dict[str, z3.ArithRef]]] = []
            for tr in t.outgoing(s.name):
                avail = self.present(self.reads[tr.id], x)
                tried = z3.And(at, avail, *[z3.Not(e) for e in earlier])
                n0 = len(self.ctx.obligations)
                g = self.ctx.bool(tr.guard, env, tried)
                obs += [StepObligation(f"transition {tr.id} guard", s.name, ob)
                        for ob in self.ctx.obligations[n0:]]
                en = z3.And(avail, g)
                fire = z3.And(at, en, *[z3.Not(e) for e in earlier])
                env2 = dict(env)
                regs2 = dict(c.regs)
                for a in tr.assignments:
                    n0 = len(self.ctx.obligations)
                    v = self.ctx.num(a.expr, env2, fire)
                    obs += [StepObligation(f"transition {tr.id} set {a.register}", s.name, ob)
                            for ob in self.ctx.obligations[n0:]]
                    env2[a.register] = v
                    regs2[a.register] = v
                branches.append((en, self.sid[tr.target], self.tid[tr.id], regs2))
                earlier.append(en)
            for en, target, tix, regs2 in reversed(branches):
                nxt_state = z3.If(en, z3.IntVal(target), nxt_state)
                nxt_fired = z3.If(en, z3.IntVal(tix), nxt_fired)
                nxt_regs = {r: z3.If(en, regs2[r], nxt_regs[r]) for r in nxt_regs}
            rel.append(z3.Implies(at, z3.And(c2.state == nxt_state, fired == nxt_fired,
                                             *[c2.regs[r] == nxt_regs[r] for r in c.regs])))
        rel.append(self.state_range(c))
        outs, oobs = self.outputs(c2, x)
        obs += oobs
        defined = z3.And(*[z3.Implies(o.ob.when, o.ob.ok) for o in obs])
        return Step(rel, defined, fired, outs, obs)

    def link(self, x: Tick, out: Mapping[str, z3.ArithRef], x2: Tick) -> list[z3.BoolRef]:
        """Environment assumptions between the ticks ``x`` and ``x2`` (see :class:`Options`)."""
        parts: list[z3.BoolRef] = []
        for i in self.table.inputs:
            both = z3.And(z3.Not(x.miss[i.name]), z3.Not(x2.miss[i.name]))
            a, b = x.values[i.name], x2.values[i.name]
            if self.options.max_step and i.max_step is not None:
                m = _real(i.max_step)
                parts.append(z3.Implies(both, z3.And(b - a <= m, a - b <= m)))
            if self.options.odometer == i.name:
                sp = out["speed"]
                parts.append(z3.Implies(both, z3.And(z3.Implies(sp > 0, b >= a),
                                                     z3.Implies(sp < 0, b <= a),
                                                     z3.Implies(sp == 0, b == a))))
        return parts

    def prop(self, expr: Expr, states: Sequence[str] | None, c: Config, x: Tick,
             out: Mapping[str, z3.ArithRef]) -> z3.BoolRef:
        """An invariant expression at a post-tick configuration (not an engine obligation)."""
        record, self.ctx._record = self.ctx._record, False
        try:
            body = self.ctx.bool(expr, {**self.env(c, x), **out})
        finally:
            self.ctx._record = record
        if states is None:
            return body
        return z3.Implies(z3.Or(*[c.state == self.sid[s] for s in states]), body)


def _name_of(term: z3.ExprRef) -> str:
    return str(term).split("@", 1)[-1]


def _real(v: float) -> z3.ArithRef:
    from baliza.verify.solver.encode import rational

    return rational(float(v))


# ----------------------------------------------------------------------------- properties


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
            parts.append(v >= _real(lo))
        if hi is not None:
            parts.append(v <= _real(hi))
        return z3.And(*parts)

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
        return z3.Implies(c.state == enc.sid[state], z3.Or(*gs))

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


# ----------------------------------------------------------------------------- replay


_CONTROLLERS: dict[int, tuple[Table, Any]] = {}


def _controller(table: Table) -> Any:
    from baliza.fsm.engine import TableController

    hit = _CONTROLLERS.get(id(table))
    if hit is None or hit[0] is not table:
        if len(_CONTROLLERS) > 8:
            _CONTROLLERS.clear()
        hit = (table, TableController(table, record=False))
        _CONTROLLERS[id(table)] = hit
    ctl = hit[1]
    ctl.reset()
    return ctl


def replay(table: Table, inputs: Sequence[Mapping[str, float]]) -> tuple[list[dict[str, Any]],
                                                                         str | None]:
    """Run the reference engine (:class:`fsm.engine.TableController`, from its
    initial state) on ``inputs``; the trace rows and the engine's error, if any."""
    from baliza.fsm.engine import ControllerError

    ctl = _controller(table)
    rows: list[dict[str, Any]] = []
    for k, x in enumerate(inputs):
        regs_before = ctl.registers
        state_before = ctl.state
        try:
            r = ctl.step(x)
        except ControllerError as exc:
            rows.append({"step": k, "source": state_before, "state": state_before,
                         "inputs": dict(x), "registers": regs_before, "outputs": {},
                         "transition": None, "error": str(exc)})
            return rows, str(exc)
        rows.append({"step": k, "source": r.source, "state": r.state, "inputs": dict(r.inputs),
                     "registers": dict(r.registers),
                     "outputs": {"speed": r.speed, "steer": r.steer},
                     "transition": r.transition})
    return rows, None


def confirm(table: Table, inputs: Sequence[Mapping[str, float]],
            accept: Callable[[list[dict[str, Any]], str | None], bool],
            expected: Sequence[str] | None = None, tries: int = 12,
            seed: int = 0) -> list[dict[str, Any]] | None:
    """Replay ``inputs`` and probes around them; the first trace ``accept`` takes.

    A model found by z3 often sits exactly on a guard's boundary, where float
    rounding may decide the other way. The probes first nudge, one at a time, the
    readings of the first tick where the replay leaves the states z3 predicted
    (``expected``, the state after each tick) by relative epsilons in both
    directions, then every reading of the last ticks together (both signs, then
    seeded random signs). Every probe is a real input sequence, replayed in full.
    """
    rows, err = replay(table, inputs)
    if accept(rows, err):
        return rows
    domains = {i.name: (i.lo, i.hi) for i in table.inputs}

    def nudged(v: float, name: str, sign: float, eps: float) -> float:
        lo, hi = domains[name]
        return min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))

    probes: list[list[dict[str, float]]] = []
    if expected is not None:
        got = [r["state"] if "error" not in r else "!" for r in rows]
        j = next((i for i, (a, b) in enumerate(zip(got, expected, strict=False)) if a != b),
                 len(inputs) - 1)
        j = min(j, len(inputs) - 1)
        for eps in (1e-12, 1e-9, 1e-6, 1e-3):
            for name, v in inputs[j].items():
                if math.isnan(v):
                    continue
                for sign in (1.0, -1.0):
                    p = [dict(x) for x in inputs]
                    p[j][name] = nudged(v, name, sign, eps)
                    probes.append(p)
    rng = random.Random(seed)
    for n in range(tries):
        eps = (1e-9, 1e-6, 1e-3)[n % 3]
        p = []
        for x in inputs:
            y = {}
            for k, v in x.items():
                sign = (1.0, -1.0)[n // 3 % 2] if n < 6 else rng.choice((-1.0, 0.0, 1.0))
                y[k] = v if math.isnan(v) else nudged(v, k, sign, eps)
            p.append(y)
        probes.append(p)
    for p in probes:
        rows, err = replay(table, p)
        if accept(rows, err):
            return rows
    return None


# ----------------------------------------------------------------------------- unrolling


class Unrolling:
    """An incremental unrolling from the initial configuration in one solver."""

    def __init__(self, enc: Encoder, solver: z3.Solver) -> None:
        self.enc = enc
        self.solver = solver
        self.configs = [enc.config("0")]
        self.ticks: list[Tick] = []
        self.steps: list[Step] = []
        self.defined: list[z3.BoolRef] = []
        self._side = 0
        solver.add(enc.initial(self.configs[0]))

    def _flush(self) -> None:
        side = self.enc.ctx.side
        if len(side) > self._side:
            self.solver.add(*side[self._side:])
            self._side = len(side)

    def extend(self) -> None:
        k = len(self.ticks)
        enc = self.enc
        x = enc.tick(str(k))
        c2 = enc.config(str(k + 1))
        st = enc.step(self.configs[-1], x, c2)
        s = self.solver
        s.add(*st.relation)
        d = z3.Bool(f"{enc.prefix}defined@{k}")
        s.add(d == st.defined)
        if self.ticks:
            s.add(*enc.link(self.ticks[-1], self.steps[-1].outputs, x))
        self.ticks.append(x)
        self.steps.append(st)
        self.configs.append(c2)
        self.defined.append(d)
        self._flush()

    def until(self, k: int) -> list[z3.BoolRef]:
        """Assumptions for "ticks 0..k-1 are defined" (the last one as an assumption)."""
        return self.defined[:k]

    def trace_inputs(self, model: z3.ModelRef, n: int) -> list[dict[str, float]]:
        out = []
        for x in self.ticks[:n]:
            row = {}
            for name, v in x.values.items():
                missing = z3.is_true(model.eval(x.miss[name], model_completion=True))
                row[name] = math.nan if missing else model_value(model, v)
            out.append(row)
        return out

    def model_states(self, model: z3.ModelRef, n: int) -> list[str]:
        return [self.enc.states[model.eval(c.state, model_completion=True).as_long()]
                for c in self.configs[1:n + 1]]


def new_solver(options: Options) -> z3.Solver:
    """A solver with the budget of ``options`` (``rlimit`` per query, ``timeout`` backstop)."""
    return budget_solver(options.rlimit, options.timeout)


def timed_check(s: z3.Solver, options: Options, *assumptions: z3.BoolRef
                ) -> tuple[z3.CheckSatResult, str]:
    """``s.check(*assumptions)`` and, for ``unknown``, the reason (budget or backstop)."""
    t0 = time.perf_counter()
    res = s.check(*assumptions)
    if res != z3.unknown:
        return res, ""
    return res, unknown_reason(s.reason_unknown(), options.rlimit, options.timeout,
                               time.perf_counter() - t0)


def same_states(rows: list[dict[str, Any]], states: list[str]) -> bool:
    return [r["state"] for r in rows] == states and all("error" not in r for r in rows)


# ----------------------------------------------------------------------------- analysis


@dataclass
class PropStatus:
    prop: Prop
    verdict: Verdict = Verdict.UNKNOWN
    how: str = ""
    witness: list[dict[str, Any]] | None = None
    seconds: float = 0.0


@dataclass
class Analysis:
    """Reachability, invariants and the proved facts other checks build on.

    Run :meth:`run` once; :attr:`proved` then holds the properties proved for
    every reachable post-tick configuration (used as a sound over-approximation
    of the reachable configurations by :mod:`verify.guards` and :mod:`verify.partial`).
    """

    table: Table
    options: Options = field(default_factory=Options)
    reach: dict[str, PropStatus] = field(default_factory=dict)
    props: dict[str, PropStatus] = field(default_factory=dict)
    proved: list[Prop] = field(default_factory=list)
    bmc: Unrolling | None = None
    reached_depth: int = 0
    notes: list[str] = field(default_factory=list)
    witnesses: list[list[dict[str, Any]]] = field(default_factory=list)
    fires: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.enc = Encoder(self.table, self.options, prefix="")
        self.solver = new_solver(self.options)
        self.bmc = Unrolling(self.enc, self.solver)

    # -- BMC -----------------------------------------------------------------------

    def unroll_to(self, k: int) -> Unrolling:
        assert self.bmc is not None
        while len(self.bmc.ticks) < k:
            self.bmc.extend()
        return self.bmc

    def find(self, target: Callable[[int, Unrolling], z3.BoolRef], depth: int,
             accept: Callable[[list[dict[str, Any]], str | None, int], bool],
             start: int = 1, defined_last: bool = True
             ) -> tuple[Verdict | None, list[dict[str, Any]] | None, str]:
        """Shortest trace (k = start..depth ticks) where ``target(k)`` holds, replayed.

        Returns ``(VIOLATED, rows, "")`` for a confirmed witness, ``(None, None, "")``
        when there is none up to ``depth``, ``(UNKNOWN, None, reason)`` otherwise.
        """
        reason = ""
        for k in range(start, depth + 1):
            u = self.unroll_to(k)
            assumptions = u.until(k) if defined_last else u.until(k - 1)
            res, why = timed_check(self.solver, self.options, *assumptions, target(k, u))
            if res == z3.sat:
                m = self.solver.model()
                ins = u.trace_inputs(m, k)
                states = u.model_states(m, k)

                def ok(r: list[dict[str, Any]], e: str | None, k: int = k) -> bool:
                    return accept(r, e, k)

                rows = confirm(self.table, ins, ok, states)
                if rows is not None:
                    self.witnesses.append(rows)
                    return Verdict.VIOLATED, rows, ""
                reason = (f"z3 found a {k}-tick trace (under abstraction or real arithmetic) "
                          "that the float replay did not confirm")
            elif res == z3.unknown:
                # deeper unrollings only get harder: do not spend the budget again
                reason = f"solver: {why} at depth {k} (deeper depths not tried)"
                break
        if reason:
            return Verdict.UNKNOWN, None, reason
        return None, None, ""

    def run_reachability(self) -> None:
        """Shortest replayed traces entering every state and firing every transition.

        One query per round asks for *any* uncovered target at depth ``k``; a
        confirmed trace covers every state it visits and every transition it
        fires (with its prefix as the witness)."""
        t0 = time.perf_counter()
        for s in self.table.states:
            st = PropStatus(state_absent_prop(self.table, s.name))
            self.reach[s.name] = st
            if s.initial:
                st.verdict, st.how = Verdict.VIOLATED, "initial state"
        sid, tid = self.enc.sid, self.enc.tid

        def cover(rows: list[dict[str, Any]]) -> None:
            for i, r in enumerate(rows):
                st = self.reach[r["state"]]
                if st.verdict is not Verdict.VIOLATED:
                    st.verdict, st.witness = Verdict.VIOLATED, rows[:i + 1]
                    st.how = f"reached in {i + 1} ticks"
                if r.get("transition") and r["transition"] not in self.fires:
                    self.fires[r["transition"]] = rows[:i + 1]

        for k in range(1, self.options.depth + 1):
            if all(st.verdict is Verdict.VIOLATED for st in self.reach.values()) and \
                    all(t.id in self.fires for t in self.table.transitions):
                break
            u = self.unroll_to(k)
            self.reached_depth = k
            tried: set[str] = set()
            while True:
                todo_s = [n for n, st in self.reach.items()
                          if st.verdict is not Verdict.VIOLATED and n not in tried]
                todo_t = [t.id for t in self.table.transitions
                          if t.id not in self.fires and t.id not in tried]
                if not todo_s and not todo_t:
                    break
                target = z3.Or(*[u.configs[k].state == sid[n] for n in todo_s],
                               *[u.steps[k - 1].fired == tid[n] for n in todo_t])
                res, why = timed_check(self.solver, self.options, *u.until(k), target)
                if res == z3.unknown:
                    for n in todo_s:
                        self.reach[n].how = f"solver: {why}"
                    break
                if res != z3.sat:
                    break
                m = self.solver.model()
                states = u.model_states(m, k)
                fired = m.eval(u.steps[k - 1].fired, model_completion=True).as_long()
                name = states[-1] if states[-1] in todo_s else self.table.transitions[fired].id
                tried.add(name)
                ins = u.trace_inputs(m, k)
                last_state, last_tr = states[-1], (self.table.transitions[fired].id
                                                   if fired >= 0 else None)

                def ok(r: list[dict[str, Any]], e: str | None, last_state: str = last_state,
                       last_tr: str | None = last_tr) -> bool:
                    return e is None and r[-1]["state"] == last_state and \
                        r[-1]["transition"] == last_tr

                rows = confirm(self.table, ins, ok, states)
                if rows is not None:
                    self.witnesses.append(rows)
                    cover(rows)
                elif name in self.reach:
                    self.reach[name].how = (f"z3 reaches it in {k} ticks (states {states}) but "
                                            "the float replay did not confirm")
        for st in self.reach.values():
            st.seconds = time.perf_counter() - t0

    # -- induction -----------------------------------------------------------------

    def _induction_frame(self, k: int, tag: str) -> tuple[z3.Solver, list[Config], list[Tick],
                                                          list[dict[str, z3.ArithRef]], Encoder]:
        """A path of k+1 post-tick configurations from an arbitrary start (for k-induction)."""
        enc = Encoder(self.table, self.options, prefix=f"{tag}.")
        s = new_solver(self.options)
        c = enc.config("1")
        x = enc.tick("0")
        outs, obs = enc.outputs(c, x)
        s.add(enc.in_domain(x), enc.state_range(c))
        s.add(*[z3.Implies(o.ob.when, o.ob.ok) for o in obs])
        configs, ticks, outputs = [c], [x], [outs]
        for i in range(k):
            x2 = enc.tick(str(i + 1))
            c2 = enc.config(str(i + 2))
            st = enc.step(configs[-1], x2, c2)
            s.add(*st.relation, st.defined, *enc.link(ticks[-1], outputs[-1], x2))
            configs.append(c2)
            ticks.append(x2)
            outputs.append(st.outputs)
        s.add(*enc.ctx.side)
        return s, configs, ticks, outputs, enc

    def houdini(self, candidates: list[Prop]) -> list[Prop]:
        """The largest subset of ``candidates`` that is 1-inductive and holds after tick 1."""
        # base case: after the first tick, in a solver of its own holding one tick
        # only (the BMC solver holds the whole unrolling of the reachability search,
        # every model of which must extend to all its ticks: far slower, same answer)
        benc = Encoder(self.table, self.options, prefix="b.")
        bs = new_solver(self.options)
        u = Unrolling(benc, bs)
        u.extend()
        terms = {p.id: p.build(benc, u.configs[1], u.ticks[0], u.steps[0].outputs)
                 for p in candidates}
        bs.add(*benc.ctx.side[u._side:])
        u._side = len(benc.ctx.side)
        alive = self._filter(bs, u.until(1), candidates, terms)
        s, cs, xs, outs, enc = self._induction_frame(1, "h")
        hyp = {p.id: z3.Bool(f"hyp.{p.id}") for p in alive}
        goal = {}
        for p in alive:
            s.add(z3.Implies(hyp[p.id], p.build(enc, cs[0], xs[0], outs[0])))
            goal[p.id] = p.build(enc, cs[1], xs[1], outs[1])
        s.add(*enc.ctx.side)
        if alive and timed_check(s, self.options, *[hyp[q.id] for q in alive])[0] != z3.sat:
            # the hypotheses and one tick are inconsistent (or the solver gave up):
            # nothing can be concluded from an empty frame
            self.notes.append("induction frame inconsistent or unknown; no lemma kept")
            return []
        alive = self._filter(s, [], alive, goal, hyp)
        return alive

    @staticmethod
    def _filter(s: z3.Solver, base: list[z3.BoolRef], cands: list[Prop],
                goal: Mapping[str, z3.BoolRef],
                hyp: Mapping[str, z3.BoolRef] | None = None) -> list[Prop]:
        """Drop candidates until no goal of the survivors can be falsified.

        One query asks for a model falsifying *some* goal; every goal false in it
        is dropped (with ``hyp``, the survivors' hypotheses are re-assumed: Houdini).
        An ``unknown`` answer falls back to one query per candidate, dropping
        those not proved."""
        alive = list(cands)
        while alive:
            assume = base + ([hyp[p.id] for p in alive] if hyp is not None else [])
            res = s.check(*assume, z3.Or(*[z3.Not(goal[p.id]) for p in alive]))
            if res == z3.unsat:
                break
            if res == z3.sat:
                m = s.model()
                bad = [p for p in alive
                       if z3.is_false(m.eval(goal[p.id], model_completion=True))]
                if bad:
                    alive = [p for p in alive if p not in bad]
                    continue
            kept = []
            for p in alive:
                if s.check(*assume, z3.Not(goal[p.id])) == z3.unsat:
                    kept.append(p)
            if kept == alive:
                break
            alive = kept
        return alive

    def k_induction(self, p: Prop, lemmas: list[Prop]) -> tuple[int | None, str]:
        """Smallest k in 2..options.induction for which ``p`` is k-inductive (with
        ``lemmas`` assumed everywhere and the simple-path constraint); the base case
        is covered by the BMC the caller ran to at least that depth."""
        reason = ""
        for k in range(2, self.options.induction + 1):
            s, cs, xs, outs, enc = self._induction_frame(k, f"k{k}")
            for i in range(k + 1):
                for q in lemmas:
                    s.add(q.build(enc, cs[i], xs[i], outs[i]))
            for i in range(k):
                s.add(p.build(enc, cs[i], xs[i], outs[i]))
                for j in range(i):
                    s.add(_distinct(cs[i], cs[j]))
            goal = z3.Not(p.build(enc, cs[k], xs[k], outs[k]))
            s.add(*enc.ctx.side)
            res, why = timed_check(s, self.options, goal)
            if res == z3.unsat:
                return k, ""
            if res == z3.unknown:
                reason = f"solver: {why} at k={k}"
        return None, reason or f"not k-inductive for k <= {self.options.induction}"

    def run(self) -> None:
        """Reachability, then induction over the candidate set, then BMC refutation."""
        t = self.table
        self.run_reachability()
        table_props = [invariant_prop(t, inv) for inv in t.invariants]
        ranges = [range_prop(t, r) for r in t.registers if r.lo is not None or r.hi is not None]
        unreached = [st.prop for st in self.reach.values() if st.verdict is not Verdict.VIOLATED]
        cands = ranges + table_props + unreached + aux_props(t)
        t0 = time.perf_counter()
        proved = self.houdini(cands)
        hseconds = time.perf_counter() - t0
        self.proved = list(proved)
        proved_ids = {p.id for p in proved}
        for p in ranges + table_props:
            st = PropStatus(p)
            self.props[p.id] = st
            if p.id in proved_ids:
                st.verdict, st.how = Verdict.PROVED, "1-inductive (with the other proved lemmas)"
                st.seconds = hseconds
        for p in unreached:
            st = self.reach[p.id.split(".", 1)[1]]
            if p.id in proved_ids:
                st.verdict, st.how = Verdict.PROVED, "unreachable: proved by induction"
        # the rest: BMC for a counterexample, then k-induction
        for p in ranges + table_props:
            st = self.props[p.id]
            if st.verdict is Verdict.PROVED:
                continue
            t1 = time.perf_counter()

            def target(k: int, u: Unrolling, p: Prop = p) -> z3.BoolRef:
                term = z3.Not(p.build(self.enc, u.configs[k], u.ticks[k - 1],
                                      u.steps[k - 1].outputs))
                self.solver.add(*self.enc.ctx.side[u._side:])
                u._side = len(self.enc.ctx.side)
                return term

            def accept(rows: list[dict[str, Any]], err: str | None, k: int,
                       p: Prop = p) -> bool:
                return err is None and len(rows) == k and p.holds(rows[-1]) is False

            verdict, rows, reason = self.find(target, self.options.depth, accept)
            if verdict is Verdict.VIOLATED:
                st.verdict, st.witness = Verdict.VIOLATED, rows
                st.how = f"counterexample in {len(rows or [])} ticks"
            else:
                k, why = self.k_induction(p, self.proved)
                if k is not None and k <= self.options.depth:
                    st.verdict, st.how = Verdict.PROVED, f"{k}-inductive (simple paths)"
                    self.proved.append(p)
                else:
                    st.how = (reason + "; " if reason else "") + \
                        f"no counterexample within {self.options.depth} ticks; {why}"
            st.seconds = time.perf_counter() - t1

    # -- for other checks ------------------------------------------------------------

    def frame(self, tag: str) -> Frame:
        """A configuration over-approximating every configuration the engine can be in
        before a tick: the initial one, or a post-tick one satisfying every proved
        property (a sound over-approximation of the reachable set)."""
        enc = Encoder(self.table, self.options, prefix=f"{tag}.")
        s = new_solver(self.options)
        c = enc.config("c")
        x0 = enc.tick("prev")
        outs, obs = enc.outputs(c, x0)
        post = z3.And(enc.in_domain(x0), *[z3.Implies(o.ob.when, o.ob.ok) for o in obs],
                      *[p.build(enc, c, x0, outs) for p in self.proved])
        s.add(enc.state_range(c), z3.Or(enc.initial(c), post))
        return Frame(enc, s, c, x0, outs)

    def facts(self, enc: Encoder, c: Config, x: Tick,
              out: Mapping[str, z3.ArithRef]) -> list[z3.BoolRef]:
        """The proved properties at a post-tick configuration of ``enc``."""
        return [p.build(enc, c, x, out) for p in self.proved]


@dataclass
class Frame:
    """See :meth:`Analysis.frame`; add ``enc.ctx.side`` before checking."""

    enc: Encoder
    solver: z3.Solver
    config: Config
    prev: Tick
    outputs: dict[str, z3.ArithRef]
    _n: int = field(default=0, init=False)

    def flush(self) -> None:
        self.solver.add(*self.enc.ctx.side[self._n:])
        self._n = len(self.enc.ctx.side)


def _distinct(a: Config, b: Config) -> z3.BoolRef:
    return z3.Or(a.state != b.state, *[a.regs[r] != b.regs[r] for r in a.regs])


# ----------------------------------------------------------------------------- results


def results(an: Analysis) -> list[Result]:
    """Reachability and invariant results of an :class:`Analysis` that has run."""
    t = an.table
    assume = an.options.assumptions
    suffix = f" (assuming {'; '.join(assume)})" if assume else ""
    out: list[Result] = []
    for name, st in an.reach.items():
        s = t.state(name)
        sloc = Location.of(s.loc)
        if s.initial:
            continue
        if st.verdict is Verdict.VIOLATED:
            out.append(Result(f"reach.{name}", "reach.state", Verdict.PROVED, sloc,
                              f"state {name} is reachable: {st.how}",
                              witness={"trace": st.witness}, severity="info",
                              seconds=st.seconds))
        elif st.verdict is Verdict.PROVED:
            out.append(Result(f"reach.{name}", "reach.state", Verdict.VIOLATED, sloc,
                              f"state {name} can never be entered (proved by induction "
                              f"over the transition relation){suffix}", severity="error",
                              seconds=st.seconds))
        else:
            out.append(Result(f"reach.{name}", "reach.state", Verdict.UNKNOWN, sloc,
                              f"state {name}: not reached within {an.reached_depth} ticks and "
                              f"not proved unreachable ({st.how or 'no witness'})",
                              severity="warning", seconds=st.seconds))
    for pid, st in an.props.items():
        p = st.prop
        loc = Location.of(p.loc) if p.loc else None
        if st.verdict is Verdict.PROVED:
            msg = f"{p.description}: proved for every reachable tick ({st.how}){suffix}"
        elif st.verdict is Verdict.VIOLATED:
            msg = f"{p.description}: violated after {len(st.witness or [])} ticks (replayed)"
        else:
            msg = f"{p.description}: unknown: {st.how}"
        out.append(Result(pid, p.kind, st.verdict, loc, msg,
                          witness={"trace": st.witness} if st.witness else None,
                          severity="error", seconds=st.seconds))
    return out
