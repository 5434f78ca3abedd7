"""Guard checks, per state, over the declared input domains and the proved facts.

The domain of a state ``s`` is every configuration the engine can be in before a
tick while in ``s`` -- over-approximated soundly by :meth:`verify.solver.analysis.Analysis.frame`
(the initial configuration, or any configuration satisfying every property
proved by induction, which includes the proved register ranges) -- combined with
every *present* reading in its declared range.

``guard.dead`` (error)
    the guard can never hold there (unsat): the transition can never fire.
``guard.shadowed`` (error)
    the guard can hold, but only where an earlier (higher-priority) guard holds
    too: priority makes the transition dead.
``guard.fires`` (info)
    proved live: a trace on which it fires, found by BMC and replayed on the engine.
``guard.overlap`` (warning)
    two guards of the same state can hold together; the earlier one wins. The
    witness values are confirmed by evaluating both guards in floats; they lie in
    the over-approximated domain and are not necessarily reachable.
``guard.gap`` (info, or error for a ``complete: true`` state)
    no guard holds for some present readings: the machine stays. For a complete
    state the gap must be shown on a replayed engine trace to be ``violated``;
    a gap only in the over-approximated domain is ``unknown``.

Verdicts on the *unsat* side (dead, shadowed, disjoint, no gap) are proofs over
the over-approximation, hence sound.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import z3

from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.expr import Name
from baliza.rules.model import Table, Transition
from baliza.verify.progress import note
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.analysis import Analysis, Frame
from baliza.verify.solver.numerals import model_value
from baliza.verify.solver.options import new_solver, timed_check
from baliza.verify.solver.transition import Encoder, Unrolling


def _point(fr: Frame, x: Any, m: z3.ModelRef, state: str) -> dict[str, Any]:
    return {"state": state,
            "registers": {r: model_value(m, v) for r, v in fr.config.regs.items()},
            "inputs": {i: model_value(m, v) for i, v in x.values.items()}}


def _eval_guards(table: Table, trs: list[Transition], point: dict[str, Any]) -> list[bool] | None:
    env = {**table.constants, **point["registers"], **point["inputs"]}
    try:
        return [bool(compile_scalar(t.guard)(env)) for t in trs]
    except EvalError:
        return None


#: Inputs whose range ends :func:`_probe` combines at most (2**this corners).
CORNER_INPUTS = 5


def _probe(table: Table, point: dict[str, Any],
           ok: Callable[[dict[str, Any]], bool],
           trs: list[Transition] | None = None) -> dict[str, Any] | None:
    """``point`` or the first nudged copy of it (one value moved by a relative
    epsilon; inputs kept in range) on which ``ok`` holds in floats; then, with the
    registers kept, the inputs that the guards of ``trs`` read at the ends of their
    ranges (every combination of the first :data:`CORNER_INPUTS` in table order).

    z3 likes models on a guard's boundary, where the float evaluation may decide
    the other way; a nudged point is an equally valid witness. A model inside the
    slack of a transcendental function's enclosure is usually still a witness once
    a reading is pushed to its end (a threshold on one reading holds at an end of
    its range if anywhere)."""
    if ok(point):
        return point
    doms = {i.name: (i.lo, i.hi) for i in table.inputs}
    got = _nudged(point, ok, doms)
    if got is not None or not trs:
        return got
    reads = set().union(*(t.guard.names() for t in trs))
    names = [i.name for i in table.inputs if i.name in reads][:CORNER_INPUTS]
    for bits in range(2 ** len(names)):
        ins = dict(point["inputs"])
        for k, n in enumerate(names):
            ins[n] = float(doms[n][bits >> k & 1])
        cand = {**point, "inputs": ins}
        if ok(cand):
            return cand
    return None


def _nudged(point: dict[str, Any], ok: Callable[[dict[str, Any]], bool],
            doms: dict[str, tuple[float, float]]) -> dict[str, Any] | None:
    """The first copy of ``point`` with one value moved by a relative epsilon on which
    ``ok`` holds."""
    for eps in (1e-12, 1e-9, 1e-6, 1e-3):
        for group in ("inputs", "registers"):
            for name, v in point[group].items():
                for sign in (1.0, -1.0):
                    w = v + sign * eps * max(1.0, abs(v))
                    if group == "inputs":
                        lo, hi = doms[name]
                        w = min(hi, max(lo, w))
                    cand = {**point, group: {**point[group], name: w}}
                    if ok(cand):
                        return cand
    return None


def _pins(table: Table, enc: Encoder, trs: list[Transition]) -> dict[str, z3.BoolRef]:
    """For every constant the guards of ``trs`` read whose term is not the engine's
    float itself (a transcendental constant, enclosed): "equals that float",
    exactly. A query under these decides a boundary the enclosure leaves open."""
    out = {}
    for n in sorted(set().union(*(t.guard.names() for t in trs)) & set(table.constants)):
        term = enc.ctx.const(n)
        if not z3.is_rational_value(term):
            out[n] = term == enc.real(table.constants[n])
    return out


def _both(table: Table, pair: list[Transition]) -> Callable[[dict[str, Any]], bool]:
    def ok(p: dict[str, Any]) -> bool:
        return _eval_guards(table, pair, p) == [True, True]

    return ok


def guard_results(table: Table, an: Analysis) -> list[Result]:
    """All guard results of ``table`` (``an`` must have run)."""
    out: list[Result] = []
    for k, s in enumerate(table.states):
        note("guards (states)", k, len(table.states))
        trs = list(table.outgoing(s.name))
        if not trs:
            continue
        out.extend(_state(table, an, s.name, trs, s.complete))
    note("guards (states)", len(table.states), len(table.states))
    return out


def _state(table: Table, an: Analysis, state: str, trs: list[Transition],
           complete: bool) -> list[Result]:
    t0 = time.perf_counter()
    fr = an.frame(f"g.{state}")
    enc = fr.enc
    x = enc.tick("now")
    env = enc.env(fr.config, x)
    sv = fr.solver
    sv.add(fr.config.state == enc.sid[state], enc.in_domain(x),
           *[z3.Not(x.miss[n]) for n in x.miss])
    # each guard with the conditions under which the engine evaluates it without
    # failing (its partial operations defined)
    guards, defs = [], []
    for t in trs:
        n_ob = len(enc.ctx.obligations)
        guards.append(enc.ctx.bool(t.guard, env))
        defs.append([z3.Implies(o.when, o.ok) for o in enc.ctx.obligations[n_ob:]])
    defined = [d for ds in defs for d in ds]
    fr.flush()
    res: list[Result] = []
    last = [t0]

    def tag() -> float:
        """The time since the previous result of this state: this result's own [s]."""
        now = time.perf_counter()
        dt, last[0] = now - last[0], now
        return dt

    last_why = [""]

    def check(*f: z3.BoolRef) -> tuple[z3.CheckSatResult, z3.ModelRef | None]:
        r, last_why[0] = timed_check(sv, an.options, *f)
        return r, (sv.model() if r == z3.sat else None)

    # liveness of each guard, with priority
    for i, t in enumerate(trs):
        loc = Location.of(t.guard_loc)
        # a guard that holds only where its evaluation fails never fires either
        r, _ = check(guards[i], *defs[i])
        if r == z3.unsat:
            where = " where it is defined" if defs[i] and check(guards[i])[0] != z3.unsat else ""
            res.append(Result(f"guard.dead.{t.id}", "guard.dead", Verdict.VIOLATED, loc,
                              f"transition {t.id}: its guard '{t.guard}' can never hold"
                              f"{where} in {state} (for any reading in range and any "
                              "reachable register values): the transition is dead",
                              severity="error", seconds=tag()))
            continue
        if r == z3.unknown:
            res.append(Result(f"guard.dead.{t.id}", "guard.dead", Verdict.UNKNOWN, loc,
                              f"transition {t.id}: solver: {last_why[0]}",
                              seconds=tag()))
            continue
        r2, _ = check(guards[i], *[z3.Not(g) for g in guards[:i]])
        if r2 == z3.unsat:
            by = ", ".join(p.id for p in trs[:i])
            res.append(Result(f"guard.shadowed.{t.id}", "guard.shadowed", Verdict.VIOLATED,
                              loc, f"transition {t.id} is wholly shadowed: whenever its guard "
                              f"holds, an earlier transition of {state} ({by}) fires first; "
                              "it can never fire", severity="error", seconds=tag()))
            continue
        res.append(_fires(table, an, t, loc, tag))
    # pairwise overlaps
    for i in range(len(trs)):
        for j in range(i + 1, len(trs)):
            a, b = trs[i], trs[j]
            # the id does not depend on the file order of the pair
            rid = f"guard.overlap.{state}." + "~".join(sorted((a.id, b.id)))
            loc = Location.of(b.guard_loc)
            r, m = check(guards[i], guards[j])
            if r == z3.unsat:
                res.append(Result(rid, "guard.overlap", Verdict.PROVED, loc,
                                  f"guards of {a.id} and {b.id} never hold together",
                                  severity="warning", seconds=tag()))
            elif r == z3.sat and m is not None:
                pt0 = _point(fr, x, m, state)
                got = _probe(table, pt0, _both(table, [a, b]), [a, b])
                at = ""
                if got is None:
                    # the model may sit in the enclosure of a transcendental constant:
                    # decide at the engine's value of every constant the guards read
                    pins = _pins(table, enc, [a, b])
                    if pins:
                        r, m = check(guards[i], guards[j], *pins.values())
                        at = f" at the engine's value of {', '.join(sorted(pins))}"
                        if r == z3.unsat:
                            res.append(Result(rid, "guard.overlap", Verdict.PROVED, loc,
                                              f"guards of {a.id} and {b.id} never hold "
                                              f"together{at}", severity="warning",
                                              seconds=tag()))
                            continue
                        if r == z3.sat and m is not None:
                            pt0 = _point(fr, x, m, state)
                            got = _probe(table, pt0, _both(table, [a, b]), [a, b])
                pt = got or pt0
                if got is not None:
                    res.append(Result(rid, "guard.overlap", Verdict.VIOLATED, loc,
                                      f"guards of {a.id} and {b.id} can hold together{at}; "
                                      f"{a.id} (earlier in the file) takes priority",
                                      witness=pt, severity="warning", seconds=tag()))
                else:
                    res.append(Result(rid, "guard.overlap", Verdict.UNKNOWN, loc,
                                      f"z3 found a common point of {a.id} and {b.id} that the "
                                      "float evaluation did not confirm (boundary or "
                                      "abstraction)", witness=pt, severity="warning",
                                      seconds=tag()))
            else:
                res.append(Result(rid, "guard.overlap", Verdict.UNKNOWN, loc,
                                  f"solver: {last_why[0]}", severity="warning",
                                  seconds=tag()))
    # gaps
    st = table.state(state)
    loc = Location.of(st.loc)
    sev = "error" if complete else "info"
    r, m = check(*[z3.Not(g) for g in guards])
    rid = f"guard.gap.{state}"
    if r == z3.unsat:
        res.append(Result(rid, "guard.gap", Verdict.PROVED, loc,
                          f"in {state} some guard always holds (for readings in range)",
                          severity=sev, seconds=tag()))
    elif r == z3.sat and m is not None:
        pt0 = _point(fr, x, m, state)

        def none_holds(p: dict[str, Any]) -> bool:
            ev = _eval_guards(table, trs, p)
            return ev is not None and not any(ev)

        got = _probe(table, pt0, none_holds, trs)
        if got is None and defined:
            # the point may lie where a guard fails (a partial operation, reported by
            # its own check): ask again for one where every guard is defined
            r2, m2 = check(*[z3.Not(g) for g in guards], *defined)
            if r2 == z3.sat and m2 is not None:
                pt1 = _point(fr, x, m2, state)
                got = _probe(table, pt1, none_holds, trs)
                if got is None:
                    pt0 = pt1
        pt = got or pt0
        if not complete:
            confirmed = got is not None
            res.append(Result(rid, "guard.gap", Verdict.VIOLATED if confirmed else Verdict.UNKNOWN,
                              loc, f"in {state} no guard holds for some readings in range: "
                              "the machine stays (implicit stay)", witness=pt, severity="info",
                              seconds=tag()))
        else:
            rows = stay_trace(table, an, state)
            if rows is not None:
                res.append(Result(rid, "guard.gap", Verdict.VIOLATED, loc,
                                  f"{state} is declared complete, but on this replayed trace "
                                  f"no transition fires in {state} with every reading present",
                                  witness={"trace": rows, "point": pt}, severity="error",
                                  seconds=tag()))
            else:
                res.append(Result(rid, "guard.gap", Verdict.UNKNOWN, loc,
                                  f"{state} is declared complete; no guard holds at the witness "
                                  "point of the over-approximated domain, but no engine trace "
                                  f"within {an.options.depth} ticks reaches such a gap",
                                  witness=pt, severity="error", seconds=tag()))
    else:
        res.append(Result(rid, "guard.gap", Verdict.UNKNOWN, loc,
                          f"solver: {last_why[0]}", severity=sev, seconds=tag()))
    return res


#: :func:`_fires` gives each query 1/FIRES_SHARE of the resource limit
FIRES_SHARE = 5


def _fires(table: Table, an: Analysis, t: Transition, loc: Location,
           tag: Callable[[], float]) -> Result:
    tix = an.enc.tid[t.id]
    if t.id in an.fires:  # covered by the reachability search
        rows = an.fires[t.id]
        return Result(f"guard.fires.{t.id}", "guard.fires", Verdict.PROVED, loc,
                          f"transition {t.id} fires on a replayed {len(rows)}-tick trace",
                          witness={"trace": rows}, severity="info", seconds=tag())

    def target(k: int, u: Unrolling) -> z3.BoolRef:
        return u.steps[k - 1].fired == tix

    # a coverage fact (severity info/warning): a fifth of the budget per query, not
    # again at the depths where the reachability rounds proved it impossible or
    # found no replayed trace to it, and two models that no replay confirms end it
    def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
        return err is None and len(rows) == k and rows[-1]["transition"] == t.id

    if t.id in an.never:
        known = an.known_witness(accept)
        if known is not None:  # the boxes are wrong; a replayed trace decides
            return Result(f"guard.fires.{t.id}", "guard.fires", Verdict.PROVED, loc,
                          f"transition {t.id} fires on a replayed {len(known)}-tick trace",
                          witness={"trace": known}, severity="info", seconds=tag())
        return Result(f"guard.fires.{t.id}", "guard.fires", Verdict.UNKNOWN, loc,
                      f"transition {t.id}: its guard can hold in the over-approximated "
                      "domain; not searched for, because the register boxes show it never "
                      "fires (its state is never entered, or its guard is false or fails "
                      "over the state's box), and z3 was not asked to prove that",
                      severity="warning", seconds=tag())
    done = an.unsat_at.get(t.id, set())
    tried = an.unconfirmed_at.get(t.id, {})
    verdict, found, reason = an.find(target, an.options.depth, accept, share=FIRES_SHARE,
                                     skip=lambda k: k in done or k in tried, unconfirmed=2)
    if verdict is None and tried:
        verdict, reason = Verdict.UNKNOWN, tried[max(tried)]
    if verdict is Verdict.VIOLATED:
        return Result(f"guard.fires.{t.id}", "guard.fires", Verdict.PROVED, loc,
                      f"transition {t.id} fires on a replayed {len(found or [])}-tick trace",
                      witness={"trace": found}, severity="info", seconds=tag())
    why = reason or f"no trace within {an.options.depth} ticks fires it"
    return Result(f"guard.fires.{t.id}", "guard.fires", Verdict.UNKNOWN, loc,
                  f"transition {t.id}: its guard can hold in the over-approximated domain, "
                  f"but {why}", severity="warning", seconds=tag())


def stay_trace(table: Table, an: Analysis, state: str) -> list[dict[str, Any]] | None:
    """A replayed engine trace that ends in ``state`` with every reading present and no
    transition fired, within the BMC depth; ``None`` when there is none."""
    sid = an.enc.sid[state]

    def target(k: int, u: Unrolling) -> z3.BoolRef:
        x = u.ticks[k - 1]
        return z3.And(u.configs[k - 1].state == sid, u.steps[k - 1].fired == -1,
                      *[z3.Not(mv) for mv in x.miss.values()])

    def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
        if err is not None or len(rows) != k:
            return False
        last = rows[-1]
        present = all(last["inputs"][i.name] == last["inputs"][i.name]  # not NaN
                      and i.lo <= last["inputs"][i.name] <= i.hi for i in table.inputs)
        return last["source"] == state and last["transition"] is None and present

    verdict, rows, _ = an.find(target, an.options.depth, accept)
    return rows if verdict is Verdict.VIOLATED else None


def vacuity_results(table: Table, an: Analysis) -> list[Result]:
    """``invariant.vacuity``: invariants that hold vacuously (warning)."""
    from baliza.verify.solver.structural import graph_reachable

    greach = graph_reachable(table)
    out: list[Result] = []
    for inv in table.invariants:
        rid = f"invariant.vacuity.{inv.id}"
        loc = Location.of(inv.loc)
        if inv.states is not None:
            dead = [s for s in inv.states if s not in greach
                    or an.reach[s].verdict is Verdict.PROVED]
            if len(dead) == len(inv.states):
                out.append(Result(rid, "invariant.vacuity", Verdict.VIOLATED, loc,
                                  f"invariant {inv.id} holds vacuously: its states "
                                  f"({', '.join(inv.states)}) are unreachable",
                                  severity="warning"))
                continue
        names = {n.id for n in inv.expr.walk()
                 if isinstance(n, Name) and n.kind not in ("const", "param")}
        if not names:
            out.append(Result(rid, "invariant.vacuity", Verdict.VIOLATED, loc,
                              f"invariant {inv.id} reads no input, register or output: it is "
                              "a fact about constants, not about the controller",
                              severity="warning"))
            continue
        enc = Encoder(table, an.options, prefix=f"vac.{inv.id}.", z3ctx=an.z3ctx)
        c = enc.config(f"vac.{inv.id}")
        x = enc.tick(f"vac.{inv.id}")
        outs = {o: z3.Real(f"vac.{inv.id}.{o}", an.z3ctx) for o in ("speed", "steer")}
        s = new_solver(an.options, an.z3ctx)
        term = enc.prop(inv.expr, None, c, x, outs)
        s.add(enc.in_domain(x), *enc.ctx.side)
        r, why = timed_check(s, an.options, z3.Not(term))
        if r == z3.unsat:
            out.append(Result(rid, "invariant.vacuity", Verdict.VIOLATED, loc,
                              f"invariant {inv.id} is always true, whatever the controller "
                              "does (a tautology over the input domains)", severity="warning"))
        elif r == z3.sat:
            out.append(Result(rid, "invariant.vacuity", Verdict.PROVED, loc,
                              f"invariant {inv.id} constrains the controller (it is not a "
                              "tautology and its states are reachable)", severity="warning"))
        else:
            out.append(Result(rid, "invariant.vacuity", Verdict.UNKNOWN, loc,
                              f"solver: {why}", severity="warning"))
    return out
