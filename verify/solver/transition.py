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
constraint of the tick), and :mod:`verify.solver.partial` reports it.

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

Environment assumptions (off by default, :class:`verify.solver.options.Options`):

* ``max_step``: ``|x_{k+1} - x_k| <= max_step`` for the inputs that declare it,
  when both readings are present (a missing reading breaks the chain, so the
  assumption never excludes a dropout);
* ``odometer``: the named input moves with the sign of the commanded speed
  (``speed > 0`` -> it does not decrease, ``< 0`` -> it does not increase,
  ``== 0`` -> it stays) -- the encoder counts the signed distance driven.

Verdicts obtained under an assumption say so in their message. Real arithmetic
is used throughout (constants are the engine's floats, except those defined by
transcendental functions, which are enclosed); witnesses are always replayed on
:class:`fsm.engine.TableController` in floats before being reported
(:mod:`verify.solver.replay`).

:class:`Encoder` builds the terms of one tick (:meth:`Encoder.step`) over
symbolic configurations and inputs; :class:`Unrolling` chains ticks from the
initial configuration in one solver, for bounded model checking.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import z3

from baliza.rules.expr import Expr
from baliza.rules.model import OUTPUTS, Table
from baliza.verify.solver.encode import Ctx, Obligation
from baliza.verify.solver.numerals import model_value, rational
from baliza.verify.solver.options import Options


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
class LastReadings:
    """Per input: whether a reading was present so far, the last present one, and
    the ticks since it (1 = the tick before). See :meth:`Encoder.link`."""

    seen: dict[str, z3.BoolRef]
    value: dict[str, z3.ArithRef]
    ticks: dict[str, z3.ArithRef]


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
    """Symbolic semantics of one table (shared by all checks of a run).

    Every term is made in ``z3ctx``, the run's z3 context (a new one if omitted);
    ``prefix`` names the variables apart from those of the run's other encoders."""

    def __init__(self, table: Table, options: Options | None = None, prefix: str = "",
                 z3ctx: z3.Context | None = None) -> None:
        self.table = table
        self.options = options or Options()
        self.ctx = Ctx(table, prefix) if z3ctx is None else Ctx(table, prefix, z3ctx)
        #: the z3 context of every term and solver of this encoder
        self.z3ctx = self.ctx.z3ctx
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
        p, zc = self.prefix, self.z3ctx
        return Config(z3.Int(f"{p}state@{tag}", zc),
                      {r.name: z3.Real(f"{p}{r.name}@{tag}", zc) for r in self.table.registers})

    def tick(self, tag: str) -> Tick:
        p, zc = self.prefix, self.z3ctx
        return Tick({i.name: z3.Real(f"{p}{i.name}@{tag}", zc) for i in self.table.inputs},
                    {i.name: z3.Bool(f"{p}miss.{i.name}@{tag}", zc) for i in self.table.inputs})

    def real(self, v: float) -> z3.ArithRef:
        """The exact rational of a float, in the encoder's context."""
        return rational(float(v), self.z3ctx)

    def initial(self, c: Config) -> z3.BoolRef:
        t = self.table
        return z3.And(c.state == self.sid[t.initial.name],
                      *[c.regs[r.name] == self.real(r.init) for r in t.registers])

    def in_domain(self, x: Tick) -> z3.BoolRef:
        parts: list[z3.BoolRef] = []
        for i in self.table.inputs:
            v = x.values[i.name]
            parts.append(z3.And(v >= self.real(i.lo), v <= self.real(i.hi)))
            if not self.options.missing:
                parts.append(z3.Not(x.miss[i.name]))
        return z3.And(*parts, self.z3ctx)

    def state_range(self, c: Config) -> z3.BoolRef:
        return z3.And(c.state >= 0, c.state < len(self.states))

    def env(self, c: Config, x: Tick) -> dict[str, z3.ArithRef]:
        return {**c.regs, **x.values}

    def present(self, names: frozenset[str], x: Tick) -> z3.BoolRef:
        if not names:
            return z3.BoolVal(True, self.z3ctx)
        return z3.And(*[z3.Not(x.miss[n]) for n in sorted(names)], self.z3ctx)

    # -- one tick ------------------------------------------------------------------

    def outputs(self, c: Config, x: Tick) -> tuple[dict[str, z3.ArithRef], list[StepObligation]]:
        """Outputs of configuration ``c`` (entered on a tick with inputs ``x``)."""
        obs: list[StepObligation] = []
        env = self.env(c, x)
        outs: dict[str, z3.ArithRef] = {}
        for o in OUTPUTS:
            term: z3.ArithRef = z3.RealVal(0, self.z3ctx)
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
        zc = self.z3ctx
        fired = z3.Int(f"{self.prefix}fired@{_name_of(c2.state)}", zc)
        for s in t.states:
            at = c.state == self.sid[s.name]
            env = self.env(c, x)
            earlier: list[z3.BoolRef] = []
            nxt_state: z3.ArithRef = z3.IntVal(self.sid[s.name], zc)
            nxt_regs: dict[str, z3.ArithRef] = dict(c.regs)
            nxt_fired: z3.ArithRef = z3.IntVal(-1, zc)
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
                nxt_state = z3.If(en, z3.IntVal(target, zc), nxt_state)
                nxt_fired = z3.If(en, z3.IntVal(tix, zc), nxt_fired)
                nxt_regs = {r: z3.If(en, regs2[r], nxt_regs[r]) for r in nxt_regs}
            rel.append(z3.Implies(at, z3.And(c2.state == nxt_state, fired == nxt_fired,
                                             *[c2.regs[r] == nxt_regs[r] for r in c.regs])))
        rel.append(self.state_range(c))
        outs, oobs = self.outputs(c2, x)
        obs += oobs
        defined = z3.And(*[z3.Implies(o.ob.when, o.ob.ok) for o in obs], zc)
        return Step(rel, defined, fired, outs, obs)

    def circular(self, name: str) -> bool:
        """Whether input ``name`` is a compass: unit ``rad`` and a range of exactly one
        turn. Its ``max_step`` is measured around the circle (a reading may wrap from
        ``hi`` to ``lo``)."""
        i = next(i for i in self.table.inputs if i.name == name)
        return i.unit == "rad" and abs((i.hi - i.lo) - 2 * math.pi) <= 1e-9

    def link(self, x: Tick, out: Mapping[str, z3.ArithRef], x2: Tick,
             last: LastReadings | None = None, max_step: bool = True) -> list[z3.BoolRef]:
        """Environment assumptions between the ticks ``x`` and ``x2`` (see :class:`Options`).

        ``last`` (from :meth:`last_readings`) holds, for every input, the last present
        reading up to ``x`` and the ticks since it: ``max_step`` then bounds the change
        from that reading by ``max_step`` times the ticks since it, across missing
        readings. Without ``last`` only consecutive present readings are linked.
        ``max_step=False`` leaves that assumption out (bounded model checking: its
        traces are realised under it afterwards, :func:`verify.solver.replay.realise`)."""
        parts: list[z3.BoolRef] = []
        zc = self.z3ctx
        for i in self.table.inputs:
            b = x2.values[i.name]
            if max_step and self.options.max_step and i.max_step is not None:
                if last is None:
                    prev_ok = z3.Not(x.miss[i.name])
                    a: z3.ArithRef = x.values[i.name]
                    n: z3.ArithRef = z3.IntVal(1, zc)
                else:
                    prev_ok, a, n = last.seen[i.name], last.value[i.name], last.ticks[i.name]
                m = self.real(i.max_step) * z3.ToReal(n)
                close = z3.And(b - a <= m, a - b <= m)
                if self.circular(i.name):
                    turn = self.real(i.hi) - self.real(i.lo)
                    close = z3.Or(close, b - a >= turn - m, a - b >= turn - m)
                parts.append(z3.Implies(z3.And(prev_ok, z3.Not(x2.miss[i.name])), close))
            if self.options.odometer == i.name:
                both = z3.And(z3.Not(x.miss[i.name]), z3.Not(x2.miss[i.name]))
                a = x.values[i.name]
                sp = out["speed"]
                parts.append(z3.Implies(both, z3.And(z3.Implies(sp > 0, b >= a),
                                                     z3.Implies(sp < 0, b <= a),
                                                     z3.Implies(sp == 0, b == a))))
        return parts

    def last_readings(self, x: Tick, before: LastReadings | None = None) -> LastReadings:
        """The last present readings after tick ``x`` (``before``: after the tick
        before it; ``None`` at the first tick of a path)."""
        zc = self.z3ctx
        seen, value, ticks = {}, {}, {}
        for i in self.table.inputs:
            miss = x.miss[i.name]
            if before is None:
                seen[i.name] = z3.Not(miss)
                value[i.name] = x.values[i.name]
                ticks[i.name] = z3.IntVal(1, zc)
            else:
                seen[i.name] = z3.Or(before.seen[i.name], z3.Not(miss))
                value[i.name] = z3.If(miss, before.value[i.name], x.values[i.name])
                ticks[i.name] = z3.If(miss, before.ticks[i.name] + 1, z3.IntVal(1, zc))
        return LastReadings(seen, value, ticks)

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
        return z3.Implies(z3.Or(*[c.state == self.sid[s] for s in states], self.z3ctx), body)


def _name_of(term: z3.ExprRef) -> str:
    return str(term).split("@", 1)[-1]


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

    def flush(self) -> None:
        """Add the side conditions the encoder made since the last flush to the solver."""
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
        d = z3.Bool(f"{enc.prefix}defined@{k}", enc.z3ctx)
        s.add(d == st.defined)
        if self.ticks:
            # max_step is left out: a deep enough chain of it is beyond z3's nonlinear
            # arithmetic; every trace found is realised under it when replayed
            s.add(*enc.link(self.ticks[-1], self.steps[-1].outputs, x, max_step=False))
        self.ticks.append(x)
        self.steps.append(st)
        self.configs.append(c2)
        self.defined.append(d)
        self.flush()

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
