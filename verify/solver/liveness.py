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

import time
from collections.abc import Mapping, Sequence
from typing import Any

import z3

from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.model import Table, Transition
from baliza.verify.progress import note
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.guards import stay_trace
from baliza.verify.solver.numerals import rational, to_float
from baliza.verify.solver.options import new_solver, timed_check
from baliza.verify.solver.replay import REACH_REALISE_BUDGET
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


#: Candidate readings the stuck analysis may collect for one state before it gives
#: up (``unknown``); every round of its refinement adds one.
STUCK_CANDIDATES = 16

#: Passes of the bounded search for a stuck trace (each pass that refutes a trace
#: adds the reading that frees it and searches again).
STUCK_PASSES = 3


def _exact(val: z3.ExprRef) -> z3.ExprRef:
    """A model value as a rational numeral (algebraic numbers rounded to 30 digits:
    a candidate, never a verdict, rests on it)."""
    if z3.is_algebraic_value(val):
        return val.approx(30)
    return val


def _blocked(enc: Encoder, trs: Sequence[Transition], c: Config,
             reading: Mapping[str, z3.ExprRef]) -> z3.BoolRef:
    """``no guard of trs holds at configuration c for this reading`` (the readings
    fixed to numerals), with the encoding's side constraints of these guards taken
    back out of ``enc`` and put inside (they define auxiliaries of this term only).

    The auxiliaries stay free: the term over-approximates the configurations where
    the reading frees none of ``trs``, which is the sound side for a proof that
    every configuration is freed by one of a set of readings."""
    ctx = enc.ctx
    n_side, n_def, n_valid = len(ctx.side), len(ctx.side_defined), len(ctx.valid)
    env: dict[str, Any] = {**c.regs, **reading}
    guards = [ctx.bool(t.guard, env) for t in trs]
    side = list(ctx.side[n_side:])
    del ctx.side[n_side:], ctx.side_defined[n_def:], ctx.valid[n_valid:]
    return z3.And(*side, z3.Not(z3.Or(*guards, enc.z3ctx)), enc.z3ctx)


class _Blocks:
    """The :func:`_blocked` terms of one configuration, one per candidate reading,
    built once each (a function application shared by two of them is one variable,
    whose lemmas the first term carries: they are always assumed together)."""

    def __init__(self, enc: Encoder, trs: Sequence[Transition], c: Config) -> None:
        self.enc, self.trs, self.c = enc, trs, c
        self.terms: list[z3.BoolRef] = []

    def of(self, readings: Sequence[Mapping[str, z3.ExprRef]]) -> list[z3.BoolRef]:
        for x in readings[len(self.terms):]:
            self.terms.append(_blocked(self.enc, self.trs, self.c, x))
        return list(self.terms)


def _freeing(table: Table, an: Analysis, trs: Sequence[Transition],
             regs: Mapping[str, z3.ExprRef]) -> tuple[str, dict[str, z3.ExprRef] | None, str]:
    """At the registers ``regs`` (numerals, taken exactly): ``("stuck", None, "")``
    when z3 proves that no reading within the declared ranges (all present) makes a
    guard of ``trs`` hold, ``("free", reading, "")`` with a reading that may, or
    ``("unknown", None, why)``.

    The auxiliaries of the guards' encoding are existential here, so ``stuck`` is
    sound (the true values satisfy the side constraints), while a ``free`` reading
    is only a candidate."""
    enc = Encoder(table, an.options, prefix="stuck.", z3ctx=an.z3ctx)
    c = enc.config("c")
    x = enc.tick("x")
    # the registers substituted, not equated: a function of registers only becomes
    # a function of a numeral, enclosed tightly (lemmas.numeral_enclosure)
    env = {**enc.env(c, x), **{k: v for k, v in regs.items() if k in c.regs}}
    guards = [enc.ctx.bool(t.guard, env) for t in trs]
    s = new_solver(an.options, an.z3ctx)
    s.add(enc.in_domain(x), *[z3.Not(m) for m in x.miss.values()], *enc.ctx.side)
    r, why = timed_check(s, an.options, z3.Or(*guards, an.z3ctx))
    if r == z3.unsat:
        return "stuck", None, ""
    if r == z3.unknown:
        return "unknown", None, why
    m = s.model()
    return "free", {i.name: _exact(m.eval(x.values[i.name], model_completion=True))
                    for i in table.inputs}, ""


def _corners(table: Table, read: set[str], z3ctx: z3.Context) -> list[dict[str, z3.ExprRef]]:
    """The first candidate readings: every combination of the bounds of the inputs the
    guards read (at most half of :data:`STUCK_CANDIDATES`; the others at their lower
    bound). A threshold on one input is freed at a bound if anywhere."""
    names = sorted(read)
    out: list[dict[str, z3.ExprRef]] = []
    for bits in range(2 ** len(names)):
        if len(out) >= STUCK_CANDIDATES // 2:
            break
        out.append({i.name: rational(i.hi if i.name in names and bits >> names.index(i.name) & 1
                                     else i.lo, z3ctx) for i in table.inputs})
    return out


def _float_regs(regs: Mapping[str, Any], z3ctx: z3.Context) -> dict[str, z3.ExprRef]:
    return {k: rational(float(v), z3ctx) for k, v in regs.items()
            if isinstance(v, float | int) and not isinstance(v, bool)}


def _refine(table: Table, an: Analysis, trs: Sequence[Transition], solver: z3.Solver,
            enc: Encoder, c: Config, readings: list[dict[str, z3.ExprRef]]
            ) -> tuple[str, str]:
    """Is there a configuration ``c`` allowed by ``solver`` that no reading frees?

    Counterexample-guided, with quantifier-free queries only: ask for a ``c`` that
    none of the candidate ``readings`` frees (unsat: every configuration is freed by
    one of them, ``"proved"``); at that ``c``, ask for a reading that frees it (none:
    ``"stuck"``, a configuration of the over-approximation that no reading frees);
    otherwise add that reading to ``readings`` (in place) and ask again. ``"unknown"``
    when the solver gives up, ``"open"`` when :data:`STUCK_CANDIDATES` readings do
    not settle it (the lemmas that abstract a function of the registers leave room
    on both sides of its true value). Returns the answer and, unless ``proved``,
    the reason."""
    blocks = _Blocks(enc, trs, c)
    while True:
        r, why = timed_check(solver, an.options, *blocks.of(readings))
        if r == z3.unsat:
            return "proved", ""
        if r == z3.unknown:
            return "unknown", f"solver: {why}"
        if len(readings) >= STUCK_CANDIDATES:
            return "open", (f"{STUCK_CANDIDATES} candidate readings did not settle "
                            "whether some configuration is freed by none")
        m = solver.model()
        regs = {k: _exact(m.eval(v, model_completion=True)) for k, v in c.regs.items()}
        verdict, reading, why = _freeing(table, an, trs, regs)
        if verdict == "stuck":
            return "stuck", ""
        if reading is None:
            return "unknown", f"solver: {why}"
        readings.append(reading)


def stuck_results(table: Table, an: Analysis,
                  guard_results: Mapping[str, Result]) -> list[Result]:
    """``liveness.stuck.STATE`` (error) for every reachable, non-final state with
    outgoing transitions whose guards read an input (register-only states are
    :func:`deadlock_results`): can the machine stay there forever whatever the
    sensors read?

    * ``proved``: in every configuration of the state that the proved invariants
      allow, one of a finite set of readings within the declared ranges makes a
      guard hold (found by counterexample-guided refinement, :func:`_refine`, with
      quantifier-free queries only).
    * ``violated``: a replayed trace enters the state, and at its registers z3
      proves that no reading within range makes any guard hold (exact
      arithmetic); or every transition out of the state is dead.
    * ``unknown`` (severity warning): such registers exist in the
      over-approximation, but no trace within the BMC depth reaches them, or the
      solver or the refinement gave up.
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
                f"({ids}) is dead: {st.name} is never left (stuck; where a guard holds "
                "only with an operation the engine cannot evaluate, the run raises there)",
                witness={"trace": reach.witness} if reach.witness else None,
                seconds=time.perf_counter() - t0, details={"transitions": [t.id for t in trs]}))
            continue
        # first with the registers unconstrained (cheap, and enough when the inputs
        # alone decide), then over the proved over-approximation of the reachable
        # set; the candidate readings found carry over
        corners = _corners(table, read & inputs, an.z3ctx)
        readings = list(corners)
        bare = Encoder(table, an.options, prefix=f"lb.{st.name}.", z3ctx=an.z3ctx)
        answer, why = _refine(table, an, trs, new_solver(an.options, an.z3ctx), bare,
                              bare.config("c"), readings)
        if answer != "proved":
            fr = an.frame(f"l.{st.name}")
            fr.solver.add(fr.config.state == an.enc.sid[st.name])
            fr.flush()
            answer, why = _refine(table, an, trs, fr.solver, fr.enc, fr.config, readings)
        what = f"no reading within the declared ranges makes a guard of {ids} hold"
        if answer == "proved":
            out.append(Result(
                rid, "liveness.stuck", Verdict.PROVED, loc,
                f"in every configuration of {st.name} allowed by the proved invariants, one "
                f"of {len(readings)} reading(s) within the declared ranges makes a "
                f"guard of {ids} hold: {st.name} is never stuck",
                seconds=time.perf_counter() - t0))
            continue
        # the search for a trace starts from the corners only: the readings the
        # refinement added free configurations that the lemmas' slack admits, and
        # each one makes every query of the search dearer
        rows, search = (_stuck_trace(table, an, st.name, trs, list(corners))
                        if answer in ("stuck", "open") else (None, ""))
        if rows is not None:
            out.append(Result(
                rid, "liveness.stuck", Verdict.VIOLATED, loc,
                f"{st.name} is entered on this replayed trace with {_registers(rows)}, and "
                f"there {what} (proved by z3, exact arithmetic): {st.name} is never left (stuck)",
                witness={"trace": rows}, seconds=time.perf_counter() - t0,
                details={"transitions": [t.id for t in trs]}))
            continue
        # the bounded search's own reason when it found traces it could not replay
        reached = (f"the bounded search for a trace to one: {search}" if search else
                   f"no trace within {an.options.depth} ticks reaches one")
        reason = (why if answer == "unknown" else
                  f"{why}; {reached}" if answer == "open" else
                  f"z3 finds configurations of {st.name} in the over-approximation where "
                  f"{what}; {reached}")
        out.append(Result(rid, "liveness.stuck", Verdict.UNKNOWN, loc,
                          f"{st.name} may be stuck: {reason}", severity="warning",
                          seconds=time.perf_counter() - t0))
    return out


def _stuck_trace(table: Table, an: Analysis, state: str, trs: Sequence[Transition],
                 readings: list[dict[str, z3.ExprRef]]
                 ) -> tuple[list[dict[str, Any]] | None, str]:
    """A replayed trace whose last tick starts in ``state`` at registers where no
    reading in range makes a guard hold (proved again at the replayed floats), or
    ``None`` and why the bounded search found none (``""``: no such trace).

    The bounded search asks for a configuration of ``state`` that none of the
    candidate ``readings`` frees; a replayed trace that some reading frees after all
    adds that reading (in place) and, after the pass, the search runs again (at
    most :data:`STUCK_PASSES` passes)."""
    sid = an.enc.sid[state]

    blocks: dict[int, _Blocks] = {}

    def target(k: int, u: Unrolling) -> z3.BoolRef:
        c = u.configs[k - 1]
        b = blocks.setdefault(k, _Blocks(u.enc, trs, c))
        return z3.And(c.state == sid, *b.of(readings), an.z3ctx)

    seen: dict[tuple[tuple[str, float], ...], bool] = {}
    guards = [compile_scalar(t.guard) for t in trs]

    def freed_in_floats(regs: Mapping[str, Any]) -> bool:
        # cheap first: a candidate reading under which the engine's own evaluation
        # of a guard holds frees these registers (no z3 query needed)
        for x in readings:
            env = {**table.constants, **regs, **{n: to_float(v) for n, v in x.items()}}
            for g in guards:
                try:
                    if g(env) is True:
                        return True
                except (EvalError, ValueError, OverflowError, ZeroDivisionError):
                    continue
        return False

    def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
        if err is not None or not rows or rows[-1]["source"] != state \
                or rows[-1]["transition"] is not None:
            return False
        regs = rows[-1]["registers"]
        key = tuple(sorted(regs.items()))
        if key not in seen and freed_in_floats(regs):
            seen[key] = False
        if key not in seen:
            verdict, reading, _ = _freeing(table, an, trs, _float_regs(regs, an.z3ctx))
            seen[key] = verdict == "stuck"
            if reading is not None and len(readings) < STUCK_CANDIDATES:
                readings.append(reading)
        return seen[key]

    reason = ""
    for _ in range(STUCK_PASSES):
        n = len(readings)
        # an unknown here is a warning: a fifth of the budget per query, and two
        # models that no replay confirms end the pass
        verdict, rows, reason = an.find(target, an.options.depth, accept, share=5,
                                        realise_budget=REACH_REALISE_BUDGET, unconfirmed=2)
        if verdict is Verdict.VIOLATED:
            return rows, ""
        if len(readings) == n or verdict is None:
            break
    return None, reason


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
