"""Per-state behaviour of two tables, by z3, and whether a difference is reachable.

Both tables are compiled by the one translator of the verifier
(:class:`baliza.verify.solver.transition.Encoder`, the tick relation of
:mod:`baliza.fsm.engine`) into one z3 context. Their translators share ``pi``,
the constants defined alike and the transcendental applications
(:meth:`baliza.verify.solver.encode.Ctx.share`), so ``atan(l / R)`` of one is
``atan(l / R)`` of the other and an unchanged table is *proved* equal to itself.

**Locally** (:func:`local`), for every state present in both tables, the two
ticks start from the same state with the same values of the registers both
declare (each within the declared ranges of both tables; a register of one table
only is free within its range) and read the same inputs (each a value within its
declared range or *no reading*; where the two tables declare different ranges, a
reading inside one range only is no reading for the other table, as in the
engines). z3 is asked, for each kind of behaviour, whether the two tables can
fire different transitions, go to different states, assign different values to
a register, command different outputs or fail differently (a partial operation).
Each answer ``sat`` is a witness point, replayed in floats on both reference
engines (and on points nudged by relative epsilons, since z3 likes boundaries);
only a replayed difference is reported ``violated``, the others ``unknown``.
The pair of transitions fired is blocked and the question asked again, so every
pair of rules that behaves differently gets its own witness (at most
:data:`MAX_WITNESSES` per state and kind).

**Reachability** (:func:`reachability`): the same question over the proved
invariants of both tables (:class:`baliza.verify.solver.analysis.Analysis`; a
sound over-approximation of the reachable configurations). Unsat there proves
the difference unreachable. Otherwise both tables are unrolled in lockstep from
their initial states, on the same inputs, up to the depth of the options, and
the shortest trace on which they first differ in that state and kind is
searched and replayed from the initial states. When every local question is
unsat over the invariants and the initial configurations correspond, the two
machines are proved to behave alike on every reachable tick (by induction).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import z3

from baliza.rules.model import Table
from baliza.verify.diff.model import (
    REACHABLE,
    UNDECIDED,
    UNREACHABLE,
    Difference,
    Equivalence,
    StateResult,
)
from baliza.verify.diff.replay import differs, kinds_of, one_tick, trace
from baliza.verify.diff.source import Side
from baliza.verify.diff.structure import (
    Pairing,
    loc_of,
    output_loc,
    same_constants,
    transition_key_loc,
)
from baliza.verify.results import Location, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.numerals import model_value, rational
from baliza.verify.solver.options import Options, new_solver, timed_check
from baliza.verify.solver.transition import Config, Encoder, Step, Tick

#: Witnesses per state and kind of behaviour at most (one per pair of transitions fired).
MAX_WITNESSES = 12

#: Relative epsilons of the nudged replays of a witness point.
NUDGES = (1e-12, 1e-9, 1e-6, 1e-3)


@dataclass
class _Tick:
    """The inputs of one tick for both tables (see :meth:`Product.tick`)."""

    old: Tick
    new: Tick
    constraints: list[z3.BoolRef]
    raw: dict[str, tuple[z3.ArithRef, z3.BoolRef]]


@dataclass
class _Pair:
    """One tick of both tables from ``pre`` to ``post``."""

    pre: tuple[Config, Config]
    x: _Tick
    post: tuple[Config, Config]
    old: Step
    new: Step
    diffs: dict[tuple[str, str], z3.BoolRef] = field(default_factory=dict)

    def defined(self) -> z3.BoolRef:
        return z3.And(self.old.defined, self.new.defined)

    def question(self, kind: str, item: str) -> z3.BoolRef:
        """The tables differ in (kind, item) on this tick (both defined, but for ``error``)."""
        d = self.diffs[(kind, item)]
        return d if kind == "error" else z3.And(d, self.defined())


class Product:
    """Both tables' tick relations in one z3 context (see the module docstring)."""

    def __init__(self, old: Table, new: Table, pairing: Pairing, options: Options,
                 z3ctx: z3.Context) -> None:
        self.old, self.new, self.pairing, self.options = old, new, pairing, options
        self.z3ctx = z3ctx
        self.eo = Encoder(old, options, prefix="o.", z3ctx=z3ctx)
        self.en = Encoder(new, options, prefix="n.", z3ctx=z3ctx)
        self.en.ctx.share(self.eo.ctx, same_constants(old, new))
        new_regs = {r.name for r in new.registers}
        self.shared = [r.name for r in old.registers if r.name in new_regs]
        self.kinds = kinds_of(old, new)
        old_states = [s.name for s in old.states]
        back = {v: k for k, v in pairing.states.items()}
        self.state_code_new = {j: (old_states.index(back[s.name]) if s.name in back else 1000 + j)
                               for j, s in enumerate(new.states)}
        old_ids = [t.id for t in old.transitions]
        tback = {v: k for k, v in pairing.transitions.items()}
        self.tr_code_new = {j: (old_ids.index(tback[t.id]) if t.id in tback else 1000 + j)
                            for j, t in enumerate(new.transitions)}
        self._flushed: dict[int, int] = {}

    # -- variables -------------------------------------------------------------------
    def configs(self, tag: str, share: bool) -> tuple[Config, Config]:
        """Pre-tick (``share``: the registers both declare are one variable) or
        post-tick configurations of both tables."""
        zc = self.z3ctx
        regs_o: dict[str, z3.ArithRef] = {}
        for r in self.old.registers:
            name = r.name if share and r.name in self.shared else f"o.{r.name}"
            regs_o[r.name] = z3.Real(f"{name}@{tag}", zc)
        regs_n: dict[str, z3.ArithRef] = {}
        for r in self.new.registers:
            regs_n[r.name] = regs_o[r.name] if share and r.name in self.shared else \
                z3.Real(f"n.{r.name}@{tag}", zc)
        return (Config(z3.Int(f"o.state@{tag}", zc), regs_o),
                Config(z3.Int(f"n.state@{tag}", zc), regs_n))

    def tick(self, tag: str) -> _Tick:
        """The inputs of one tick: one raw reading per input name, seen by each table
        through its own declared range (outside it: no reading)."""
        zc = self.z3ctx
        old_in = {i.name: i for i in self.old.inputs}
        new_in = {i.name: i for i in self.new.inputs}
        xo = Tick({}, {})
        xn = Tick({}, {})
        cons: list[z3.BoolRef] = []
        raw: dict[str, tuple[z3.ArithRef, z3.BoolRef]] = {}
        for name in list(old_in) + [n for n in new_in if n not in old_in]:
            a, b = old_in.get(name), new_in.get(name)
            v = z3.Real(f"{name}@{tag}", zc)
            miss = z3.Bool(f"miss.{name}@{tag}", zc)
            raw[name] = (v, miss)
            if a is not None and b is not None and (a.lo, a.hi) != (b.lo, b.hi):
                cons.append(z3.And(v >= rational(min(a.lo, b.lo), zc),
                                   v <= rational(max(a.hi, b.hi), zc)))
                for side, i, tk in (("o", a, xo), ("n", b, xn)):
                    lo, hi = rational(i.lo, zc), rational(i.hi, zc)
                    out = z3.Or(v < lo, v > hi)
                    vs = z3.Real(f"{side}.{name}@{tag}", zc)
                    ms = z3.Bool(f"{side}.miss.{name}@{tag}", zc)
                    cons += [ms == z3.Or(miss, out), vs == z3.If(out, lo, v)]
                    tk.values[name], tk.miss[name] = vs, ms
                continue
            for decl, tk in ((a, xo), (b, xn)):
                if decl is not None:
                    tk.values[name], tk.miss[name] = v, miss
        return _Tick(xo, xn, cons, raw)

    def step(self, pre: tuple[Config, Config], x: _Tick, post: tuple[Config, Config]) -> _Pair:
        so = self.eo.step(pre[0], x.old, post[0])
        sn = self.en.step(pre[1], x.new, post[1])
        pr = _Pair(pre, x, post, so, sn)
        fo, fn = so.fired, self._code(sn.fired, self.tr_code_new)
        for kind, item in self.kinds:
            if kind == "fires":
                d = fo != fn
            elif kind == "target":
                d = post[0].state != self._code(post[1].state, self.state_code_new)
            elif kind == "register":
                d = post[0].regs[item] != post[1].regs[item]
            elif kind == "output":
                d = so.outputs[item] != sn.outputs[item]
            else:
                d = so.defined != sn.defined
            pr.diffs[(kind, item)] = d
        return pr

    def _code(self, term: z3.ArithRef, codes: Mapping[int, int]) -> z3.ArithRef:
        out: z3.ArithRef = term
        if all(k == v for k, v in codes.items()):
            return out
        out = z3.IntVal(-1, self.z3ctx)
        for j, c in codes.items():
            out = z3.If(term == j, z3.IntVal(c, self.z3ctx), out)
        return out

    def relation(self, pr: _Pair) -> list[z3.BoolRef]:
        return [*pr.old.relation, *pr.new.relation, *pr.x.constraints]

    def flush(self, solver: z3.Solver) -> None:
        """Add the side conditions both translators made since the last flush."""
        for ctx in (self.eo.ctx, self.en.ctx):
            n = self._flushed.get(id(ctx), 0)
            if len(ctx.side) > n:
                solver.add(*ctx.side[n:])
                self._flushed[id(ctx)] = len(ctx.side)

    def at(self, cfg: tuple[Config, Config], state: str) -> z3.BoolRef:
        new_state = self.pairing.states[state]
        return z3.And(cfg[0].state == self.eo.sid[state], cfg[1].state == self.en.sid[new_state])

    def declared(self, cfg: tuple[Config, Config]) -> z3.BoolRef:
        """The registers within the declared ranges of both tables."""
        parts: list[z3.BoolRef] = []
        for t, c, enc in ((self.old, cfg[0], self.eo), (self.new, cfg[1], self.en)):
            for r in t.registers:
                v = c.regs[r.name]
                if r.lo is not None:
                    parts.append(v >= enc.real(r.lo))
                if r.hi is not None:
                    parts.append(v <= enc.real(r.hi))
        return z3.And(*parts, self.z3ctx)

    def facts(self, cfg: tuple[Config, Config], old_an: Analysis, new_an: Analysis
              ) -> z3.BoolRef:
        """Each configuration is initial, or a post-tick one satisfying every property
        its table's analysis proved (the frame of :meth:`Analysis.frame`, for both)."""
        parts = []
        for enc, c, an, side in ((self.eo, cfg[0], old_an, "o"), (self.en, cfg[1], new_an, "n")):
            x0 = enc.tick(f"{side}.prev")
            outs, obs = enc.outputs(c, x0)
            post = z3.And(enc.in_domain(x0), *[z3.Implies(o.ob.when, o.ob.ok) for o in obs],
                          *an.facts(enc, c, x0, outs))
            parts.append(z3.Or(enc.initial(c), post))
        return z3.And(*parts)

    def inputs_of(self, m: z3.ModelRef, x: _Tick) -> dict[str, float | None]:
        out: dict[str, float | None] = {}
        for name, (v, miss) in x.raw.items():
            missing = z3.is_true(m.eval(miss, model_completion=True))
            out[name] = None if missing else model_value(m, v)
        return out

    def fired_of(self, m: z3.ModelRef, pr: _Pair) -> tuple[int, int]:
        return (m.eval(pr.old.fired, model_completion=True).as_long(),
                m.eval(pr.new.fired, model_completion=True).as_long())


# ------------------------------------------------------------------ locations
def element_loc(table: Table, element: str | None) -> Location | None:
    """The line of an engine error's element (``transition X guard``, ``state S steer``)."""
    if not element:
        return None
    words = element.split()
    try:
        if words[0] == "transition":
            t = table.transition(words[1])
            if words[2] == "set":
                a = next(a for a in t.assignments if a.register == words[3])
                return loc_of(a.loc)
            return loc_of(t.guard_loc)
        if words[0] == "state":
            return loc_of(output_loc(table.state(words[1]), words[2]))
    except (KeyError, IndexError, StopIteration):
        return None
    return None


def _locs(o: Side, n: Side, p: Pairing, state: str, kind: str, item: str,
          a: Mapping[str, Any], b: Mapping[str, Any]) -> tuple[Location | None, Location | None]:
    """Where a difference is written: OLD's and NEW's lines of the rules involved."""
    old, new = o.table, n.table
    ta = old.transition(a["transition"]) if a.get("transition") else None
    tb = new.transition(b["transition"]) if b.get("transition") else None
    back = {v: k for k, v in p.transitions.items()}
    # the counterpart of what the other table fired, in this table
    ca = old.transition(back[tb.id]) if tb is not None and tb.id in back else None
    cb = new.transition(p.transitions[ta.id]) if ta is not None and ta.id in p.transitions \
        else None
    ns = new.state(p.states.get(state) or b.get("source") or new.initial.name)
    os_ = old.state(state)
    if kind == "error":
        return (element_loc(old, a.get("element")) or loc_of(os_.loc),
                element_loc(new, b.get("element")) or loc_of(ns.loc))
    if kind == "output":
        sa, sb = old.state(a["state"]), new.state(b["state"])
        return loc_of(output_loc(sa, item)), loc_of(output_loc(sb, item))
    if kind == "target":
        return (transition_key_loc(o, ta, "to") if ta else loc_of(os_.loc),
                transition_key_loc(n, tb, "to") if tb else loc_of(ns.loc))
    if kind == "register":
        def assign(t: Any, reg: str) -> Location | None:
            if t is None:
                return None
            hit = next((x for x in t.assignments if x.register == reg), None)
            return loc_of(hit.loc) if hit is not None else loc_of(t.guard_loc)
        return (assign(ta, item) or assign(ca, item) or loc_of(os_.loc),
                assign(tb, item) or assign(cb, item) or loc_of(ns.loc))
    # fires: the guard that now fires, or the counterpart that no longer does
    lo = ta or (ca if ca is not None and ca.source == state else None)
    ln = tb or (cb if cb is not None and cb.source == ns.name else None)
    return (loc_of(lo.guard_loc) if lo is not None else loc_of(os_.loc),
            loc_of(ln.guard_loc) if ln is not None else loc_of(ns.loc))


# ------------------------------------------------------------------ messages
def _fmt(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _does(row: Mapping[str, Any]) -> str:
    if row.get("error"):
        return f"fails ({row['error']})"
    t = row["transition"]
    return f"fires {t} -> {row['state']}" if t else f"stays in {row['state']}"


def describe(kind: str, item: str, a: Mapping[str, Any], b: Mapping[str, Any]) -> str:
    """One line: what each table does differently."""
    if kind == "register" and not a.get("error") and not b.get("error"):
        return (f"register {item} after the tick: OLD {_fmt(a['registers'][item])}, NEW "
                f"{_fmt(b['registers'][item])} (OLD {_does(a)}, NEW {_does(b)})")
    if kind == "output" and not a.get("error") and not b.get("error"):
        unit = "mm/s" if item == "speed" else "rad"
        return (f"output {item}: OLD commands {_fmt(a['outputs'][item])} {unit} in "
                f"{a['state']}, NEW {_fmt(b['outputs'][item])} {unit} in {b['state']}")
    what = {"fires": "different transitions fire", "target": "different next states",
            "error": "one table fails"}.get(kind, kind)
    return f"{what}: OLD {_does(a)}, NEW {_does(b)}"


def _public(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: row[k] for k in ("transition", "state", "registers", "outputs", "error")}


# ------------------------------------------------------------------ local
@dataclass
class Local:
    """The local comparison of :func:`local`."""

    product: Product
    solver: z3.Solver
    tick: _Pair
    dom: z3.BoolRef
    facts: z3.BoolRef | None
    states: list[StateResult]
    differences: list[Difference]


def _confirm(o: Side, n: Side, p: Pairing, state: str, kind: str, item: str,
             point: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]] | None:
    """The witness ``point`` or a nudged copy of it on which both engines differ in (kind,
    item): ``(point, old row, new row)``; inputs stay in range, registers in their
    declared ranges."""
    old, new = o.table, n.table
    ns = p.states[state]
    doms: dict[str, tuple[float, float]] = {}
    for t in (old, new):
        for i in t.inputs:
            lo, hi = doms.get(i.name, (i.lo, i.hi))
            doms[i.name] = (min(lo, i.lo), max(hi, i.hi))
    rdom: dict[str, tuple[float, float]] = {}
    for t in (old, new):
        for r in t.registers:
            lo, hi = rdom.get(r.name, (-math.inf, math.inf))
            rdom[r.name] = (max(lo, r.lo if r.lo is not None else -math.inf),
                            min(hi, r.hi if r.hi is not None else math.inf))

    def run(pt: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]] | None:
        a = one_tick(old, state, pt["registers"]["old"], pt["inputs"])
        b = one_tick(new, ns, pt["registers"]["new"], pt["inputs"])
        return (a, b) if differs(kind, item, a, b, p) else None

    got = run(point)
    if got is not None:
        return point, *got
    shared = set(point["registers"]["old"]) & set(point["registers"]["new"])
    for eps in NUDGES:
        for group, names in (("inputs", list(point["inputs"])),
                             ("registers", sorted(set(point["registers"]["old"])
                                                  | set(point["registers"]["new"])))):
            for name in names:
                for sign in (1.0, -1.0):
                    cand = {"inputs": dict(point["inputs"]),
                            "registers": {"old": dict(point["registers"]["old"]),
                                          "new": dict(point["registers"]["new"])}}
                    if group == "inputs":
                        v = cand["inputs"][name]
                        if v is None:
                            continue
                        lo, hi = doms[name]
                        cand["inputs"][name] = min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))
                    else:
                        sides = ("old", "new") if name in shared else \
                            ("old",) if name in point["registers"]["old"] else ("new",)
                        v = cand["registers"][sides[0]][name]
                        lo, hi = rdom[name]
                        w = min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))
                        for s in sides:
                            cand["registers"][s][name] = w
                    got = run(cand)
                    if got is not None:
                        return cand, *got
    return None


def local(o: Side, n: Side, p: Pairing, options: Options, z3ctx: z3.Context,
          analyses: tuple[Analysis, Analysis] | None = None) -> Local:
    """Compare every state present in both tables (see the module docstring)."""
    P = Product(o.table, n.table, p, options, z3ctx)
    s = new_solver(options, z3ctx)
    pre = P.configs("pre", share=True)
    x = P.tick("now")
    post = P.configs("post", share=False)
    pr = P.step(pre, x, post)
    s.add(*P.relation(pr))
    dom = z3.Bool("diff.declared", z3ctx)
    s.add(z3.Implies(dom, P.declared(pre)))
    facts = None
    if analyses is not None:
        facts = z3.Bool("diff.facts", z3ctx)
        s.add(z3.Implies(facts, P.facts(pre, *analyses)))
    P.flush(s)
    states: list[StateResult] = []
    diffs: list[Difference] = []
    seen: set[str] = set()
    old, new = o.table, n.table
    for st in old.states:
        if st.name not in p.states:
            continue
        at = P.at(pre, st.name)
        for kind, item in P.kinds:
            t0 = time.perf_counter()
            found, unknown, why = 0, 0, ""
            blocks: list[z3.BoolRef] = []
            q = pr.question(kind, item)
            while len(blocks) < MAX_WITNESSES:
                r, reason = timed_check(s, options, dom, at, q, *blocks)
                if r == z3.unsat:
                    break
                if r == z3.unknown:
                    unknown += 1
                    why = reason
                    break
                m = s.model()
                point = {"state": st.name, "new_state": p.states[st.name],
                         "inputs": P.inputs_of(m, x),
                         "registers": {side: {k: model_value(m, v) for k, v in c.regs.items()}
                                       for side, c in (("old", pre[0]), ("new", pre[1]))}}
                fo, fn = P.fired_of(m, pr)
                blocks.append(z3.Not(z3.And(pr.old.fired == fo, pr.new.fired == fn)))
                got = _confirm(o, n, p, st.name, kind, item, point)
                tid_o = old.transitions[fo].id if fo >= 0 else None
                tid_n = new.transitions[fn].id if fn >= 0 else None
                base = f"{st.name}.{kind}" + (f".{item}" if item else "")
                did = f"{base}.{tid_o or '-'}~{tid_n or '-'}"
                if got is not None:
                    did = f"{base}.{got[1]['transition'] or '-'}~{got[2]['transition'] or '-'}"
                if did in seen:
                    did = f"{did}#{sum(x.startswith(did) for x in seen) + 1}"
                seen.add(did)
                if got is not None:
                    pt, a, b = got
                    found += 1
                    lo, ln = _locs(o, n, p, st.name, kind, item, a, b)
                    witness = {**point, "inputs": pt["inputs"], "registers": pt["registers"],
                               "old": _public(a), "new": _public(b)}
                    diffs.append(Difference(did, st.name, p.states[st.name], kind, item,
                                            Verdict.VIOLATED, f"in {st.name}: " +
                                            describe(kind, item, a, b), witness, lo, ln,
                                            a["transition"], b["transition"]))
                else:
                    unknown += 1
                    why = ("z3 found a point (real arithmetic, abstracted trigonometry) that "
                           "the float replay of both engines did not confirm")
                    fake = {"transition": tid_o, "state": st.name, "element": None}
                    lo, ln = _locs(o, n, p, st.name, "fires", "", fake,
                                   {"transition": tid_n, "state": p.states[st.name],
                                    "element": None})
                    diffs.append(Difference(did, st.name, p.states[st.name], kind, item,
                                            Verdict.UNKNOWN, f"in {st.name}: {kind} {item}: "
                                            f"{why}", point, lo, ln, tid_o, tid_n))
            if len(blocks) >= MAX_WITNESSES and found + unknown >= MAX_WITNESSES:
                why = why or f"stopped after {MAX_WITNESSES} witnesses"
            label = kind + (f" {item}" if item else "")
            if found:
                verdict, msg = Verdict.VIOLATED, f"{label}: {found} difference(s) replayed"
            elif unknown:
                verdict, msg = Verdict.UNKNOWN, f"{label}: {why}"
            else:
                verdict, msg = Verdict.PROVED, f"{label}: no difference (proved)"
            states.append(StateResult(st.name, p.states[st.name], kind, item, verdict, msg,
                                      seconds=time.perf_counter() - t0))
    return Local(P, s, pr, dom, facts, states, diffs)


# ------------------------------------------------------------------ reachability
def _ranges_hold(t: Table, an: Analysis) -> bool:
    """Every declared register range of ``t`` holds on every reachable tick (proved)
    and at the start."""
    for r in t.registers:
        if r.lo is None and r.hi is None:
            continue
        st = an.props.get(f"register.range.{r.name}")
        if st is None or st.verdict is not Verdict.PROVED:
            return False
        if (r.lo is not None and r.init < r.lo) or (r.hi is not None and r.init > r.hi):
            return False
    return True


def initial_mismatch(old: Table, new: Table, p: Pairing) -> str:
    """Why the initial configurations do not correspond ("" when they do)."""
    if p.new_state(old.initial.name) != new.initial.name:
        return f"the initial states differ ({old.initial.name} / {new.initial.name})"
    inits = {r.name: r.init for r in new.registers}
    bad = [r.name for r in old.registers if r.name in inits and inits[r.name] != r.init]
    if bad:
        return f"initial values differ for {', '.join(bad)}"
    return ""


def reachability(o: Side, n: Side, p: Pairing, options: Options, loc: Local,
                 analyses: tuple[Analysis, Analysis] | None) -> tuple[list[StateResult],
                                                                      list[Difference],
                                                                      Equivalence]:
    """Classify every local difference as reachable, unreachable or undecided; decide
    whether the two machines behave alike on every reachable tick."""
    P, s = loc.product, loc.solver
    old, new = o.table, n.table
    ranges_ok = analyses is not None and _ranges_hold(old, analyses[0]) and \
        _ranges_hold(new, analyses[1])
    states: list[StateResult] = []
    # every local question not proved over ranges that are invariants
    targets = [(sr.state, sr.kind, sr.item) for sr in loc.states
               if not (sr.verdict is Verdict.PROVED and ranges_ok)]
    mismatch = initial_mismatch(old, new, p)
    covered: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    why, depth = "", options.depth
    # 1. the replayed traces of the analyses (cheap: one symbolic tick each)
    if analyses is not None and targets:
        covered = _from_witnesses(o, n, p, options, loc, analyses, targets)
    # 2. proved unreachable: unsat over the proved invariants of both tables
    unreachable: set[tuple[str, str, str]] = set()
    for sr in loc.states:
        key = (sr.state, sr.kind, sr.item)
        proved = sr.verdict is Verdict.PROVED and ranges_ok
        if not proved and loc.facts is not None and key not in covered:
            r, _ = timed_check(s, options, loc.facts, P.at(loc.tick.pre, sr.state),
                               loc.tick.question(sr.kind, sr.item))
            proved = r == z3.unsat
        if proved:
            unreachable.add(key)
        states.append(StateResult(sr.state, sr.new_state, sr.kind, sr.item, sr.verdict,
                                  sr.message, proved, sr.seconds))
    # 3. the lockstep search, for what is neither reached nor excluded
    rest = [t for t in targets if t not in unreachable and t not in covered]
    if not covered and (rest or mismatch):
        covered, why, depth = _bmc(o, n, p, options, rest, generic=bool(mismatch))
    by = {(x.state, x.kind, x.item): x for x in states}
    out: list[Difference] = []
    for d in loc.differences:
        key = (d.state, d.kind, d.item)
        if key in covered:
            rows = covered[key]
            out.append(_with(d, REACHABLE, f"reachable: both tables replayed from their initial "
                             f"states in lockstep first differ here after {len(rows)} tick(s)",
                             rows))
        elif by[key].reach_proved:
            out.append(_with(d, UNREACHABLE, "unreachable: the proved invariants of both "
                             "tables exclude every configuration where it happens", None))
        elif covered:
            first = min(covered.items(), key=lambda kv: len(kv[1]))
            out.append(_with(d, UNDECIDED, f"not reached in lockstep: the tables first differ "
                             f"earlier (in {first[0][0]} after {len(first[1])} tick(s)), and "
                             "the proved invariants do not exclude it", None))
        else:
            out.append(_with(d, UNDECIDED, f"not reached within {depth} ticks from the initial "
                             "states and not excluded by the proved invariants"
                             + (f" ({why})" if why else ""), None))
    # differences only the lockstep search found (e.g. different initial values)
    for key, rows in covered.items():
        if not any((d.state, d.kind, d.item) == key for d in loc.differences):
            last = rows[-1]
            state, kind, item = key
            lo, ln = _locs(o, n, p, state, kind, item, last["old"], last["new"])
            out.append(Difference(f"{state}.{kind}" + (f".{item}" if item else "") + ".trace",
                                  state, last["new"]["source"], kind, item, Verdict.VIOLATED,
                                  f"in {state}: " + describe(kind, item, last["old"],
                                                              last["new"]),
                                  None, lo, ln, last["old"]["transition"],
                                  last["new"]["transition"], REACHABLE,
                                  f"reachable after {len(rows)} tick(s)", rows))
    if covered:
        shortest = min(covered.values(), key=len)
        eq = Equivalence(Verdict.VIOLATED, f"the tables first behave differently after "
                         f"{len(shortest)} tick(s) from their initial states (replayed)", depth)
    elif analyses is None:
        eq = Equivalence(Verdict.UNKNOWN, "reachability not analysed", depth)
    elif mismatch:
        eq = Equivalence(Verdict.UNKNOWN, f"{mismatch}; no divergence within {depth} ticks",
                         depth)
    elif all(x.reach_proved for x in states):
        eq = Equivalence(Verdict.PROVED, "the same initial configuration, and no state where "
                         "the tables can behave differently on a configuration their proved "
                         "invariants allow: they behave alike on every reachable tick "
                         "(by induction)", depth)
    else:
        open_ = [x.key for x in states if not x.reach_proved]
        eq = Equivalence(Verdict.UNKNOWN, f"no divergence within {depth} ticks, but "
                         f"{len(open_)} local question(s) are neither proved unreachable nor "
                         f"reached ({', '.join(open_[:4])}{', ...' if len(open_) > 4 else ''})"
                         + (f"; {why}" if why else ""), depth)
    return states, out, eq


def _from_witnesses(o: Side, n: Side, p: Pairing, options: Options, loc: Local,
                    analyses: tuple[Analysis, Analysis], targets: list[tuple[str, str, str]]
                    ) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """Reachable differences from the replayed traces of both analyses: every prefix
    of such a trace on which both tables run in lockstep to a target state gives
    concrete registers; z3 is asked for the inputs of one more tick that make the
    tables differ there (the registers fixed, so the question is about one tick's
    readings only), and the whole trace is replayed from the initial states."""
    P, s, pr = loc.product, loc.solver, loc.tick
    want: dict[str, list[tuple[str, str]]] = {}
    for state, kind, item in targets:
        want.setdefault(state, []).append((kind, item))
    covered: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    tried: set[tuple[str, tuple[tuple[str, float], ...]]] = set()
    traces = [w for an in analyses for w in an.witnesses]
    for rows in traces:
        ins: list[dict[str, float | None]] = [
            {k: (None if isinstance(v, float) and math.isnan(v) else v)
             for k, v in r["inputs"].items()} for r in rows]
        lock, j, _ = trace(o.table, n.table, p, ins)
        upto = len(lock) if j is None else j
        for at in range(upto + 1):
            if at == 0:
                state = o.table.initial.name
                ra, rb = o.table.initial_registers, n.table.initial_registers
            else:
                last = lock[at - 1]
                if last["old"]["error"] is not None:
                    break
                state, ra, rb = last["old"]["state"], last["old"]["registers"], \
                    last["new"]["registers"]
            if state not in want or p.new_state(state) is None:
                continue
            key = (state, tuple(sorted({**ra, **{f"n.{k}": v for k, v in rb.items()}}.items())))
            if key in tried:
                continue
            tried.add(key)
            fix = [v == rational(float(ra[r]), P.z3ctx) for r, v in pr.pre[0].regs.items()] + \
                [v == rational(float(rb[r]), P.z3ctx) for r, v in pr.pre[1].regs.items()
                 if r not in P.shared]
            for kind, item in want[state]:
                if (state, kind, item) in covered:
                    continue
                r, _ = timed_check(s, options, P.at(pr.pre, state), pr.question(kind, item),
                                   *fix)
                if r != z3.sat:
                    continue
                x = P.inputs_of(s.model(), pr.x)
                for cand in [x, *_nudges(o.table, n.table, x)]:
                    got, jj, kinds = trace(o.table, n.table, p, ins[:at] + [cand])
                    if jj == at and (kind, item) in kinds:
                        for kd, it in kinds:
                            if (kd, it) in want[state]:
                                covered.setdefault((state, kd, it), got)
                        break
    return covered


def _nudges(old: Table, new: Table, x: Mapping[str, float | None]
            ) -> Iterator[dict[str, float | None]]:
    """Copies of the readings ``x`` with one reading moved by a relative epsilon
    (:data:`NUDGES`, both signs; kept within the declared ranges)."""
    doms: dict[str, tuple[float, float]] = {}
    for t in (old, new):
        for i in t.inputs:
            lo, hi = doms.get(i.name, (i.lo, i.hi))
            doms[i.name] = (min(lo, i.lo), max(hi, i.hi))
    for eps in NUDGES:
        for name, v in x.items():
            if v is None:
                continue
            for sign in (1.0, -1.0):
                lo, hi = doms[name]
                yield {**x, name: min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))}


def _with(d: Difference, reach: str, msg: str, rows: Sequence[Mapping[str, Any]] | None
          ) -> Difference:
    from dataclasses import replace

    return replace(d, reach=reach, reach_message=msg, trace=rows)


def _bmc(o: Side, n: Side, p: Pairing, options: Options, targets: list[tuple[str, str, str]],
         generic: bool) -> tuple[dict[tuple[str, str, str], list[dict[str, Any]]], str, int]:
    """The shortest lockstep traces from the initial states on which the tables first
    differ in each target (state, kind, item), replayed. ``generic``: also any first
    difference anywhere."""
    depth = options.depth
    covered: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    if not targets and not generic:
        return covered, "", depth
    zc = z3.Context()
    P = Product(o.table, n.table, p, options, zc)
    s = new_solver(options, zc)
    cfgs = [P.configs("0", share=False)]
    s.add(P.eo.initial(cfgs[0][0]), P.en.initial(cfgs[0][1]))
    pairs: list[_Pair] = []
    locks: list[z3.BoolRef] = []
    why = ""
    tried: set[tuple[str, str, str]] = set()
    for k in range(1, depth + 1):
        x = P.tick(str(k - 1))
        post = P.configs(str(k), share=False)
        pr = P.step(cfgs[-1], x, post)
        s.add(*P.relation(pr))
        if pairs:
            last = pairs[-1]
            s.add(*P.eo.link(last.x.old, last.old.outputs, x.old),
                  *P.en.link(last.x.new, last.new.outputs, x.new))
        lock = z3.Bool(f"diff.lock@{k - 1}", zc)
        s.add(lock == z3.And(pr.defined(), z3.Not(z3.Or(*pr.diffs.values()))))
        P.flush(s)
        pairs.append(pr)
        cfgs.append(post)
        locks.append(lock)
        tried.clear()
        while True:
            todo = [t for t in targets if t not in covered and t not in tried]
            terms = {t: z3.And(P.at(pr.pre, t[0]), pr.question(t[1], t[2])) for t in todo}
            any_term = None
            if generic and not covered:
                any_term = z3.Not(lock)
            if not terms and any_term is None:
                break
            goal = z3.Or(*terms.values(), *([any_term] if any_term is not None else []))
            r, reason = timed_check(s, options, *locks[:k - 1], goal)
            if r == z3.unknown:
                why = f"solver: {reason} at depth {k}"
                return covered, why, k
            if r == z3.unsat:
                break
            m = s.model()
            ins = [P.inputs_of(m, q.x) for q in pairs]
            which = next((t for t, term in terms.items()
                          if z3.is_true(m.eval(term, model_completion=True))), None)
            rows = _confirm_trace(o.table, n.table, p, ins, m, pairs, P)
            if rows is not None:
                rows_, j, kinds = rows
                state = rows_[j]["old"]["source"]
                for kind, item in kinds:
                    key = (state, kind, item)
                    if key not in covered and (key in targets or generic):
                        covered[key] = rows_
                if which is not None and which not in covered:
                    tried.add(which)
                if generic and not covered:
                    generic = False
            elif which is not None:
                tried.add(which)
                why = (f"a {k}-tick lockstep trace found by z3 was not confirmed by the float "
                       "replay")
            else:
                generic = False
        if covered or all(t in covered for t in targets) and not generic:
            # the first divergence decides; behind it the runs are no longer in lockstep
            return covered, why, k
    return covered, why, depth


def _confirm_trace(old: Table, new: Table, p: Pairing, ins: list[dict[str, float | None]],
                   m: z3.ModelRef, pairs: list[_Pair], P: Product
                   ) -> tuple[list[dict[str, Any]], int, list[tuple[str, str]]] | None:
    """Replay the model's inputs (and nudged copies) on both engines; the rows, the
    first tick where they differ and how, if they do."""
    rows, j, kinds = trace(old, new, p, ins)
    if j is not None:
        return rows, j, kinds
    # the tick where the replay leaves the states z3 predicted
    pred = [m.eval(q.post[0].state, model_completion=True).as_long() for q in pairs]
    names = [s.name for s in old.states]
    got = [r["old"]["state"] for r in rows]
    at = next((i for i, (a, b) in enumerate(zip(got, pred, strict=False))
               if a != names[b]), len(ins) - 1)
    for x in _nudges(old, new, ins[at]):
        rows, j, kinds = trace(old, new, p, [*ins[:at], x, *ins[at + 1:]])
        if j is not None:
            return rows, j, kinds
    return None

