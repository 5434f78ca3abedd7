"""Liveness: a reachable state that can wait forever, whatever the sensors read, and
whether a final state stays reachable.

Three families, all of severity error when violated (see each function):
``liveness.deadlock`` (below), ``liveness.stuck`` (:func:`stuck_results`: states
whose guards read inputs, but no reading within range can make one hold) and
``liveness.final`` (:func:`final_reachable_results`: EF final on the guard graph).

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

import re
import time
from collections.abc import Mapping, Sequence
from typing import Any

import z3

from baliza.rules.model import Table, Transition
from baliza.verify.progress import note
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.guards import stay_trace
from baliza.verify.solver.options import new_solver, timed_check
from baliza.verify.solver.transition import Config, Encoder, Unrolling


def _registers(rows: Sequence[Mapping[str, Any]]) -> str:
    """The registers after the last row of a trace, every digit (``R=580.2370213380825``)."""
    return ", ".join(f"{k}={v!r}" for k, v in rows[-1].get("registers", {}).items())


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
            out.append(Result(
                rid, "liveness.deadlock", Verdict.VIOLATED, loc,
                f"{what}; on this replayed trace none of them holds ({_registers(rows)}) and "
                f"no reading can change that: {st.name} waits forever (deadlock)",
                witness={"trace": rows}, seconds=time.perf_counter() - t0,
                details={"transitions": [t.id for t in trs]}))
        else:
            out.append(Result(
                rid, "liveness.deadlock", Verdict.UNKNOWN, loc,
                f"{what}; none of them holds somewhere in the over-approximated domain, but no "
                f"trace within {an.options.depth} ticks reaches such a point",
                seconds=time.perf_counter() - t0))
    return out


# -- stuck: no reading can ever make a transition fire --------------------------------


def _consts(terms: Sequence[z3.ExprRef]) -> dict[str, z3.ExprRef]:
    """The uninterpreted constants of ``terms`` by name (sorted walk: deterministic)."""
    out: dict[str, z3.ExprRef] = {}
    seen: set[int] = set()
    todo = list(terms)
    while todo:
        e = todo.pop()
        if e.get_id() in seen:
            continue
        seen.add(e.get_id())
        if z3.is_const(e) and e.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            out[e.decl().name()] = e
        elif z3.is_app(e):
            todo.extend(e.children())
        elif z3.is_quantifier(e):
            todo.append(e.body())
    return dict(sorted(out.items()))


def _no_guard_can_hold(enc: Encoder, trs: Sequence[Transition], c: Config,
                       tag: str) -> z3.BoolRef:
    """``forall readings in range: no guard of trs holds`` at configuration ``c``.

    The readings of a fresh tick, and the auxiliary variables the guards' encoding
    defines, are bound; the constants of ``outer`` (the assertions already made
    about ``c``) stay free. The encoding's side constraints of these guards are
    taken back out of ``enc`` (they hold only under the quantifier)."""
    ctx = enc.ctx
    n_side, n_def, n_valid = len(ctx.side), len(ctx.side_defined), len(ctx.valid)
    n_fresh = ctx._fresh
    x = enc.tick(tag)
    env = enc.env(c, x)
    guards = [ctx.bool(t.guard, env) for t in trs]
    side = list(ctx.side[n_side:])
    del ctx.side[n_side:], ctx.side_defined[n_def:], ctx.valid[n_valid:]
    dom = [z3.And(v >= enc.real(i.lo), v <= enc.real(i.hi))
           for i in enc.table.inputs for v in (x.values[i.name],)]
    defined = z3.And(*dom, *side, enc.z3ctx)
    body = z3.Implies(defined, z3.Not(z3.Or(*guards, enc.z3ctx)))
    # bound: the readings of the fresh tick and the auxiliaries defined just now
    aux = re.compile(rf"^{re.escape(enc.prefix)}.*[!.](\d+)$")
    bound = [v for n, v in _consts([body]).items()
             if n.endswith(f"@{tag}") or ((m := aux.match(n)) is not None
                                          and int(m.group(1)) > n_fresh)]
    if not bound:
        return z3.And(defined, body)
    # ... and the guards can be evaluated for some reading (a configuration where
    # they never can, e.g. asin of a value beyond 1, is partial.*'s finding)
    return z3.And(z3.ForAll(bound, body), z3.Exists(bound, defined))


def _stuck_at(table: Table, an: Analysis, trs: Sequence[Transition],
              regs: Mapping[str, float]) -> bool:
    """Whether z3 proves that at the registers ``regs`` (floats, taken exactly) no
    reading within the declared ranges makes a guard of ``trs`` hold."""
    enc = Encoder(table, an.options, prefix="stuck.", z3ctx=an.z3ctx)
    c = enc.config("c")
    x = enc.tick("x")
    env = enc.env(c, x)
    guards = [enc.ctx.bool(t.guard, env) for t in trs]
    s = new_solver(an.options, an.z3ctx)
    s.add(enc.in_domain(x), *[z3.Not(m) for m in x.miss.values()], *enc.ctx.side,
          *[c.regs[k] == enc.real(float(v)) for k, v in regs.items() if k in c.regs])
    r, _ = timed_check(s, an.options, z3.Or(*guards, an.z3ctx))
    return r == z3.unsat


def stuck_results(table: Table, an: Analysis,
                  guard_results: Mapping[str, Result]) -> list[Result]:
    """``liveness.stuck.STATE`` (error) for every reachable, non-final state with
    outgoing transitions whose guards read an input (register-only states are
    :func:`deadlock_results`): can the machine stay there forever whatever the
    sensors read?

    * ``proved``: in every configuration of the state that the proved invariants
      allow, some reading within the declared ranges makes a guard hold (z3:
      ``exists registers. forall readings. no guard`` is unsat).
    * ``violated``: a replayed trace enters the state, and at its registers z3
      proves that no reading within range makes any guard hold (exact
      arithmetic); or every transition out of the state is dead.
    * ``unknown`` (severity warning): such registers exist in the
      over-approximation, but no trace within the BMC depth reaches them, or the
      solver gave up.
    """
    inputs = {i.name for i in table.inputs}
    out: list[Result] = []
    for k, st in enumerate(table.states):
        note("liveness (states)", k, len(table.states))
        trs = list(table.outgoing(st.name))
        reach = an.reach.get(st.name)
        if st.final or not trs or reach is None or reach.verdict is not Verdict.VIOLATED:
            continue
        read = set().union(*(t.guard.names() for t in trs))
        if not read & inputs:
            continue
        t0 = time.perf_counter()
        rid, loc = f"liveness.stuck.{st.name}", Location.of(st.loc)
        ids = ", ".join(t.id for t in trs)
        dead = [t.id for t in trs if (g := guard_results.get(f"guard.dead.{t.id}")) is not None
                and g.verdict is Verdict.VIOLATED]
        if len(dead) == len(trs):
            out.append(Result(
                rid, "liveness.stuck", Verdict.VIOLATED, loc,
                f"{st.name} is entered on this replayed trace and every transition out of it "
                f"({ids}) is dead: {st.name} is never left (stuck)",
                witness={"trace": reach.witness} if reach.witness else None,
                seconds=time.perf_counter() - t0, details={"transitions": [t.id for t in trs]}))
            continue
        # first with the registers unconstrained (cheap, and enough when the inputs
        # alone decide), then over the proved over-approximation of the reachable set
        bare = Encoder(table, an.options, prefix=f"lb.{st.name}.", z3ctx=an.z3ctx)
        c = bare.config("c")
        sb = new_solver(an.options, an.z3ctx)
        r, why = timed_check(sb, an.options,
                             _no_guard_can_hold(bare, trs, c, "any"))
        if r != z3.unsat:
            fr = an.frame(f"l.{st.name}")
            fr.solver.add(fr.config.state == an.enc.sid[st.name])
            fr.flush()
            q = _no_guard_can_hold(fr.enc, trs, fr.config, "any")
            r, why = timed_check(fr.solver, an.options, q)
        what = f"no reading within the declared ranges makes a guard of {ids} hold"
        if r == z3.unsat:
            out.append(Result(
                rid, "liveness.stuck", Verdict.PROVED, loc,
                f"in every configuration of {st.name} allowed by the proved invariants, some "
                f"reading within the declared ranges makes a guard of {ids} hold: "
                f"{st.name} is never stuck", seconds=time.perf_counter() - t0))
            continue
        rows = None if r == z3.unknown else _stuck_trace(table, an, st.name, trs)
        if rows is not None:
            out.append(Result(
                rid, "liveness.stuck", Verdict.VIOLATED, loc,
                f"{st.name} is entered on this replayed trace with {_registers(rows)}, and "
                f"there {what} (proved by z3, exact arithmetic): {st.name} is never left (stuck)",
                witness={"trace": rows}, seconds=time.perf_counter() - t0,
                details={"transitions": [t.id for t in trs]}))
            continue
        reason = (f"solver: {why}" if r == z3.unknown else
                  f"z3 finds configurations of {st.name} in the over-approximation where "
                  f"{what}, but no trace within {an.options.depth} ticks reaches one")
        out.append(Result(rid, "liveness.stuck", Verdict.UNKNOWN, loc,
                          f"{st.name} may be stuck: {reason}", severity="warning",
                          seconds=time.perf_counter() - t0))
    return out


def _stuck_trace(table: Table, an: Analysis, state: str,
                 trs: Sequence[Transition]) -> list[dict[str, Any]] | None:
    """A replayed trace whose last tick starts in ``state`` at registers where no
    reading in range makes a guard hold (checked again on the replayed floats)."""
    sid = an.enc.sid[state]

    def target(k: int, u: Unrolling) -> z3.BoolRef:
        c = u.configs[k - 1]
        return z3.And(c.state == sid, _no_guard_can_hold(u.enc, trs, c, f"stuck{k}"))

    seen: dict[tuple[tuple[str, float], ...], bool] = {}

    def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
        if err is not None or not rows or rows[-1]["source"] != state \
                or rows[-1]["transition"] is not None:
            return False
        key = tuple(sorted(rows[-1]["registers"].items()))
        if key not in seen:
            seen[key] = _stuck_at(table, an, trs, rows[-1]["registers"])
        return seen[key]

    # an unknown here is a warning: a fifth of the budget per query
    verdict, rows, _ = an.find(target, an.options.depth, accept, share=2)
    return rows if verdict is Verdict.VIOLATED else None


def liveness_results(table: Table, an: Analysis,
                     earlier: Mapping[str, Result]) -> list[Result]:
    """Every liveness result: :func:`deadlock_results`, :func:`stuck_results`, then
    :func:`final_reachable_results` (``earlier``: the results so far, by id)."""
    out = deadlock_results(table, an, earlier)
    out += stuck_results(table, an, earlier)
    out += final_reachable_results(table, an, earlier)
    return out


# -- final reachable: EF final on the guard graph -------------------------------------


def final_reachable_results(table: Table, an: Analysis,
                            earlier: Mapping[str, Result]) -> list[Result]:
    """``liveness.final.STATE`` (error) for every reachable, non-final state: can a
    final state still be reached from it (EF final)?

    Judged on the guard graph, the discrete abstraction whose edges are the
    transitions whose guard can hold in their source state (not proved dead by
    ``guard.dead``):

    * ``violated`` is sound: not even the abstraction has a path to a final
      state, so no run from that state ever finishes; the witness is the
      replayed trace that enters the state.
    * ``proved`` is a claim about the abstraction: a path of satisfiable guards
      leads to a final state (it does not prove that the world ever gives the
      readings that drive the machine along it; a loop such as SEARCH <-> MEASURE
      that may go on forever is not a deadlock).
    """
    finals = {s.name for s in table.states if s.final}
    live: dict[str, list[Transition]] = {s.name: [] for s in table.states}
    for t in table.transitions:
        g = earlier.get(f"guard.dead.{t.id}")
        if g is None or g.verdict is not Verdict.VIOLATED:
            live[t.source].append(t)
    out: list[Result] = []
    for st in table.states:
        reach = an.reach.get(st.name)
        reachable = st.initial or (reach is not None and reach.verdict is Verdict.VIOLATED)
        if st.final or not reachable:
            continue
        t0 = time.perf_counter()
        path = _path_to_final(st.name, live, finals)
        rid, loc = f"liveness.final.{st.name}", Location.of(st.loc)
        if path is not None:
            via = " -> ".join([st.name, *(t.target for t in path)])
            out.append(Result(
                rid, "liveness.final", Verdict.PROVED, loc,
                f"a final state stays reachable from {st.name} in the guard graph ({via}, "
                f"by {', '.join(t.id for t in path)}, every guard satisfiable in its source "
                "state): a claim about the abstraction, not that the readings that drive it "
                "there ever come", seconds=time.perf_counter() - t0,
                details={"path": [t.id for t in path]}))
            continue
        closed = _closure(st.name, live)
        witness = {"trace": reach.witness} if reach is not None and reach.witness else None
        out.append(Result(
            rid, "liveness.final", Verdict.VIOLATED, loc,
            f"no final state ({', '.join(sorted(finals)) or 'the table has none'}) can be "
            f"reached from {st.name}, not even in the guard graph: from {st.name} the "
            f"machine only ever visits {', '.join(closed)}, so a run that enters "
            f"{st.name} never finishes", witness=witness, seconds=time.perf_counter() - t0,
            details={"closure": closed}))
    return out


def _path_to_final(start: str, live: Mapping[str, Sequence[Transition]],
                   finals: set[str]) -> list[Transition] | None:
    """The shortest path of live transitions from ``start`` to a final state
    (breadth first, transitions in file order: deterministic)."""
    prev: dict[str, Transition | None] = {start: None}
    todo = [start]
    while todo:
        nxt: list[str] = []
        for s in todo:
            for t in live[s]:
                if t.target in prev:
                    continue
                prev[t.target] = t
                if t.target in finals:
                    path, at = [], t.target
                    while (tr := prev[at]) is not None:
                        path.append(tr)
                        at = tr.source
                    return path[::-1]
                nxt.append(t.target)
        todo = nxt
    return None


def _closure(start: str, live: Mapping[str, Sequence[Transition]]) -> list[str]:
    """The states reachable from ``start`` by live transitions, ``start`` first,
    then in the order found."""
    seen = [start]
    for s in seen:
        for t in live[s]:
            if t.target not in seen:
                seen.append(t.target)
    return seen
