"""Induction over the transition relation: Houdini for the candidate lemmas, k-induction.

Both work on an *induction frame* (:func:`induction_frame`): ``k + 1`` post-tick
configurations linked by ``k`` defined ticks from an **arbitrary** start (any
state in range, any register values, a defined tick before it). A property that
holds after the first ticks from the initial configuration (the base case) and
is preserved along every such path holds on every reachable tick.

* :func:`houdini` keeps the largest subset of candidate properties that holds
  after tick 1 and is 1-inductive *together* (each may assume all the others);
  the latched relations that hold by the table's structure
  (:func:`~baliza.verify.solver.properties.latched_by_structure`) are kept
  without a query and assumed by the others;
* :func:`k_induction` tries one property for ``k = 2 .. Options.induction`` with
  the proved lemmas assumed at every configuration and the simple-path
  constraint (the configurations of the frame pairwise distinct).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import z3

from baliza.rules.model import Table
from baliza.verify.solver.options import Options, new_solver, timed_check
from baliza.verify.solver.properties import Prop, latched_by_structure
from baliza.verify.solver.transition import Config, Encoder, Tick, Unrolling


@dataclass
class InductionFrame:
    """A path of post-tick configurations from an arbitrary start, in one solver
    (its encoder's side conditions already added)."""

    solver: z3.Solver
    configs: list[Config]
    ticks: list[Tick]
    outputs: list[dict[str, z3.ArithRef]]
    enc: Encoder


def induction_frame(table: Table, options: Options, z3ctx: z3.Context, k: int,
                    tag: str) -> InductionFrame:
    """A path of ``k + 1`` post-tick configurations from an arbitrary start."""
    enc = Encoder(table, options, prefix=f"{tag}.", z3ctx=z3ctx)
    s = new_solver(options, z3ctx)
    c = enc.config("1")
    x = enc.tick("0")
    outs, obs = enc.outputs(c, x)
    s.add(enc.in_domain(x), enc.state_range(c))
    s.add(*[z3.Implies(o.ob.when, o.ob.ok) for o in obs])
    configs, ticks, outputs = [c], [x], [outs]
    last = enc.last_readings(x)
    for i in range(k):
        x2 = enc.tick(str(i + 1))
        c2 = enc.config(str(i + 2))
        st = enc.step(configs[-1], x2, c2)
        s.add(*st.relation, st.defined, *enc.link(ticks[-1], outputs[-1], x2, last))
        last = enc.last_readings(x2, last)
        configs.append(c2)
        ticks.append(x2)
        outputs.append(st.outputs)
    s.add(*enc.ctx.side)
    return InductionFrame(s, configs, ticks, outputs, enc)


def houdini(table: Table, options: Options, z3ctx: z3.Context, candidates: list[Prop],
            notes: list[str]) -> list[Prop]:
    """The largest subset of ``candidates`` that is 1-inductive and holds after tick 1
    (a note goes to ``notes`` when the induction frame is inconsistent)."""
    # base case: after the first tick, in a solver of its own holding one tick
    # only (the BMC solver holds the whole unrolling of the reachability search,
    # every model of which must extend to all its ticks: far slower, same answer)
    # latched relations that hold by the table's structure need no query; they are
    # assumed, never re-proved, by the queries about the others
    known = latched_by_structure(table, candidates)
    known_ids = {p.id for p in known}
    rest = [p for p in candidates if p.id not in known_ids]
    benc = Encoder(table, options, prefix="b.", z3ctx=z3ctx)
    bs = new_solver(options, z3ctx)
    u = Unrolling(benc, bs)
    u.extend()
    terms = {p.id: p.build(benc, u.configs[1], u.ticks[0], u.steps[0].outputs)
             for p in rest}
    u.flush()
    alive = filter_goals(bs, u.until(1), rest, terms, options=options)
    fr = induction_frame(table, options, z3ctx, 1, "h")
    s, cs, xs, outs, enc = fr.solver, fr.configs, fr.ticks, fr.outputs, fr.enc
    hyp = {p.id: z3.Bool(f"hyp.{p.id}", z3ctx) for p in known + alive}
    goal = {}
    for p in known + alive:
        s.add(z3.Implies(hyp[p.id], p.build(enc, cs[0], xs[0], outs[0])))
    for p in alive:
        goal[p.id] = p.build(enc, cs[1], xs[1], outs[1])
    s.add(*enc.ctx.side)
    base = [hyp[p.id] for p in known]
    if alive and timed_check(s, options, *base, *[hyp[q.id] for q in alive])[0] != z3.sat:
        # the hypotheses and one tick are inconsistent (or the solver gave up):
        # nothing can be concluded from an empty frame
        notes.append("induction frame inconsistent or unknown; no lemma kept but the "
                     "structural ones")
        return known
    kept = {p.id for p in filter_goals(s, base, alive, goal, hyp, options)}
    return [p for p in candidates if p.id in known_ids or p.id in kept]


def filter_goals(s: z3.Solver, base: list[z3.BoolRef], cands: list[Prop],
                 goal: Mapping[str, z3.BoolRef],
                 hyp: Mapping[str, z3.BoolRef] | None = None,
                 options: Options | None = None) -> list[Prop]:
    """Drop candidates until no goal of the survivors can be falsified.

    One query per goal, in the candidates' order: a model falsifying it drops
    every candidate whose goal is false in that model, and (with ``hyp``, the
    survivors' hypotheses re-assumed: Houdini) the pass starts again, since the
    weaker hypotheses may falsify goals proved before. A goal whose query is
    ``unknown`` is dropped (sound: a lemma is only ever kept when proved). One
    query per goal rather than one disjunction of all: a disjunction of a dozen
    goals over trigonometric enclosures can cost z3 a hundred times the sum of
    the single queries, and single queries keep every answer the same whatever
    the other candidates are."""
    alive = list(cands)
    opts = options or Options()
    done: set[str] = set()
    while True:
        assume = base + ([hyp[p.id] for p in alive] if hyp is not None else [])
        todo = [p for p in alive if p.id not in done]
        if not todo:
            return alive
        p = todo[0]
        res, _ = timed_check(s, opts, *assume, z3.Not(goal[p.id]))
        if res == z3.unsat:
            done.add(p.id)
            continue
        bad = {p.id}
        if res == z3.sat:
            m = s.model()
            bad |= {q.id for q in alive if z3.is_false(m.eval(goal[q.id], model_completion=True))}
        alive = [q for q in alive if q.id not in bad]
        if hyp is not None:
            done.clear()


def k_induction(table: Table, options: Options, z3ctx: z3.Context, p: Prop,
                lemmas: list[Prop]) -> tuple[int | None, str]:
    """Smallest k in 2..options.induction for which ``p`` is k-inductive (with
    ``lemmas`` assumed everywhere and the simple-path constraint), and the reason
    when there is none; the base case is covered by the BMC the caller ran to at
    least that depth."""
    reason = ""
    for k in range(2, options.induction + 1):
        fr = induction_frame(table, options, z3ctx, k, f"k{k}")
        s, cs, xs, outs, enc = fr.solver, fr.configs, fr.ticks, fr.outputs, fr.enc
        for i in range(k + 1):
            for q in lemmas:
                s.add(q.build(enc, cs[i], xs[i], outs[i]))
        for i in range(k):
            s.add(p.build(enc, cs[i], xs[i], outs[i]))
            for j in range(i):
                s.add(_distinct(cs[i], cs[j]))
        goal = z3.Not(p.build(enc, cs[k], xs[k], outs[k]))
        s.add(*enc.ctx.side)
        res, why = timed_check(s, options, goal)
        if res == z3.unsat:
            return k, ""
        if res == z3.unknown:
            reason = f"solver: {why} at k={k}"
    return None, reason or f"not k-inductive for k <= {options.induction}"


def _distinct(a: Config, b: Config) -> z3.BoolRef:
    return z3.Or(a.state != b.state, *[a.regs[r] != b.regs[r] for r in a.regs])
