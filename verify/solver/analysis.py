"""Reachability and invariants: bounded model checking, then induction.

An :class:`Analysis` of a table (:meth:`Analysis.run`, once):

1. **reachability** (:meth:`Analysis.run_reachability`): bounded model checking
   from the initial configuration (:class:`verify.solver.transition.Unrolling`)
   for the shortest traces entering every state and firing every transition,
   each replayed on the engine (:func:`verify.solver.replay.confirm`);
2. **induction** (:mod:`verify.solver.induction`): Houdini over the register
   ranges, the invariants, "never in state q" for the states not reached and the
   auxiliary lemmas (:func:`verify.solver.properties.aux_props`);
3. every table property not proved so far: BMC for a replayed counterexample,
   then k-induction with the proved lemmas.

The proved properties (:attr:`Analysis.proved`) over-approximate the reachable
configurations soundly; the guard, partial-operation and output-range checks
start from that over-approximation (:meth:`Analysis.frame`) and look for their
witnesses with :meth:`Analysis.find`. :func:`results` turns the reachability
and invariant verdicts into :class:`verify.results.Result` rows.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import z3

from baliza.rules.model import Table
from baliza.verify.progress import note
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.boxes import Box, box_props, never_fire, register_boxes
from baliza.verify.solver.induction import houdini, k_induction
from baliza.verify.solver.options import Options, new_solver, timed_check
from baliza.verify.solver.properties import (
    Prop,
    aux_props,
    invariant_prop,
    range_prop,
    state_absent_prop,
)
from baliza.verify.solver.replay import (
    MAX_REALISED,
    REACH_REALISE_BUDGET,
    confirm,
    realisation_ticks,
)
from baliza.verify.solver.transition import Config, Encoder, Tick, Unrolling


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
    of the reachable configurations by :mod:`verify.solver.guards`,
    :mod:`verify.solver.partial` and :mod:`verify.solver.outputs`).
    """

    table: Table
    options: Options = field(default_factory=Options)
    #: the z3 context of every term and solver of the analysis and of the checks
    #: built on it (one per run: see :class:`verify.solver.encode.Ctx`)
    z3ctx: z3.Context = field(default_factory=z3.Context)
    reach: dict[str, PropStatus] = field(default_factory=dict)
    props: dict[str, PropStatus] = field(default_factory=dict)
    proved: list[Prop] = field(default_factory=list)
    bmc: Unrolling | None = None
    reached_depth: int = 0
    notes: list[str] = field(default_factory=list)
    witnesses: list[list[dict[str, Any]]] = field(default_factory=list)
    fires: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    #: wall time of each phase of :meth:`run` [s]: reachability, induction, refutation
    timing: dict[str, float] = field(default_factory=dict)
    #: state or transition -> the depths at which the reachability rounds proved that
    #: no trace enters it (state) or fires it (transition) at exactly that depth
    unsat_at: dict[str, set[int]] = field(default_factory=dict)
    #: Target (state or transition) -> depth -> why the reachability round found no
    #: replayed trace to it there although z3 found traces.
    unconfirmed_at: dict[str, dict[int, str]] = field(default_factory=dict)
    #: the register boxes of :mod:`verify.solver.boxes` (states never entered by the
    #: interval abstraction are missing), computed by :meth:`run_reachability`
    boxes: dict[str, Box] = field(default_factory=dict)
    #: states never entered and transitions that never fire by the boxes: not
    #: searched for by the bounded model checker
    never: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.enc = Encoder(self.table, self.options, prefix="", z3ctx=self.z3ctx)
        self.solver = new_solver(self.options, self.z3ctx)
        self.bmc = Unrolling(self.enc, self.solver)

    # -- BMC -----------------------------------------------------------------------

    def unroll_to(self, k: int) -> Unrolling:
        assert self.bmc is not None
        while len(self.bmc.ticks) < k:
            self.bmc.extend()
        return self.bmc

    def find(self, target: Callable[[int, Unrolling], z3.BoolRef], depth: int,
             accept: Callable[[list[dict[str, Any]], str | None, int], bool],
             start: int = 1, defined_last: bool = True, share: int = 1,
             skip: Callable[[int], bool] | None = None, realise_budget: int | None = None,
             unconfirmed: int | None = None
             ) -> tuple[Verdict | None, list[dict[str, Any]] | None, str]:
        """Shortest trace (k = start..depth ticks) where ``target(k)`` holds, replayed.

        ``share``: each query gets ``1/share`` of the resource limit (the searches
        whose answer can only be a warning or a note spend less); ``skip(k)``: depths
        already known to have no such trace; ``realise_budget``: replayed ticks the
        confirmation of one model may spend on realisations (default
        ``replay.REALISE_BUDGET``); ``unconfirmed``: stop after that many models whose
        replay is not accepted (a search whose models keep falling in the slack of
        an abstraction). Then the replayed traces found so far are tried
        (:meth:`known_witness`).

        Returns ``(VIOLATED, rows, "")`` for a confirmed witness, ``(None, None, "")``
        when there is none up to ``depth``, ``(UNKNOWN, None, reason)`` otherwise.
        """
        reason = ""
        misses = 0
        opts = self.options
        if share > 1 and opts.rlimit > 0:
            opts = dataclasses.replace(opts, rlimit=max(1, opts.rlimit // share))
            self.solver.set("rlimit", opts.rlimit)
        try:
            for k in range(start, depth + 1):
                if skip is not None and skip(k):
                    continue
                verdict, rows, why = self._find_at(k, target, accept, defined_last, opts,
                                                   realise_budget)
                if verdict is Verdict.VIOLATED:
                    return verdict, rows, ""
                if verdict is Verdict.UNKNOWN:
                    reason = why
                    if why.startswith("solver:"):
                        break
                    misses += 1
                    if unconfirmed is not None and misses >= unconfirmed:
                        reason = (f"{why}; {misses} such traces, deeper depths not tried")
                        break
        finally:
            if share > 1 and self.options.rlimit > 0:
                self.solver.set("rlimit", self.options.rlimit)
        # a replayed trace another check already found may be a witness too (any
        # prefix of a replayed trace is one): deterministic, in the order found
        known = self.known_witness(accept)
        if known is not None:
            return Verdict.VIOLATED, known, ""
        if reason:
            return Verdict.UNKNOWN, None, reason
        return None, None, ""

    def _find_at(self, k: int, target: Callable[[int, Unrolling], z3.BoolRef],
                 accept: Callable[[list[dict[str, Any]], str | None, int], bool],
                 defined_last: bool, opts: Options, realise_budget: int | None = None
                 ) -> tuple[Verdict | None, list[dict[str, Any]] | None, str]:
        """One depth of :meth:`find`."""
        u = self.unroll_to(k)
        assumptions = u.until(k) if defined_last else u.until(k - 1)
        res, why = timed_check(self.solver, opts, *assumptions, target(k, u))
        if res == z3.sat:
            m = self.solver.model()
            ins = u.trace_inputs(m, k)
            states = u.model_states(m, k)
            rows = confirm(self.table, ins, accept, states, options=self.options,
                           budget=realise_budget)
            if rows is not None:
                self.witnesses.append(rows)
                return Verdict.VIOLATED, rows, ""
            need = realisation_ticks(self.table, ins) if self.options.max_step else k
            reason = (f"z3 found a {k}-tick trace (under abstraction or real arithmetic) "
                      "that the float replay did not confirm")
            if need > MAX_REALISED:
                reason += (f" (realised under max_step it takes at least {need} ticks, "
                           f"more than the {MAX_REALISED} a witness may have)")
            return Verdict.UNKNOWN, None, reason
        if res == z3.unknown:
            # deeper unrollings only get harder: do not spend the budget again
            return Verdict.UNKNOWN, None, f"solver: {why} at depth {k} (deeper depths not tried)"
        return None, None, ""

    def known_witness(self, accept: Callable[[list[dict[str, Any]], str | None, int], bool]
                      ) -> list[dict[str, Any]] | None:
        """The shortest prefix, of the first replayed trace found so far that has one,
        which ``accept`` takes (``None`` if none does)."""
        for rows in list(self.witnesses):
            for n in range(1, len(rows) + 1):
                prefix = rows[:n]
                if accept(prefix, prefix[-1].get("error"), n):
                    return prefix
        return None

    # -- reachability ----------------------------------------------------------------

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
        # what the register boxes show never happens is not searched for: the
        # induction proves it (states never entered are candidates there), or the
        # result stays open; nothing is concluded from the boxes alone
        self.boxes = register_boxes(self.table)
        never = {s.name for s in self.table.states if s.name not in self.boxes}
        never |= never_fire(self.table, self.boxes)
        self.never = never
        for n in sorted(never & set(self.reach)):
            self.reach[n].how = ("not searched for: the register boxes never enter it, "
                                 "and the induction did not prove that")
        for k in range(1, self.options.depth + 1):
            note("reachability (BMC depth)", k - 1, self.options.depth)
            if all(st.verdict is Verdict.VIOLATED or n in never
                   for n, st in self.reach.items()) and \
                    all(t.id in self.fires or t.id in never for t in self.table.transitions):
                break
            u = self.unroll_to(k)
            self.reached_depth = k
            tried: set[str] = set(never)
            # transitions a model fired where the float replay did not: later rounds
            # at this depth ask for traces without them (one refused boundary, such
            # as an equality with an enclosed constant, would otherwise fail every
            # round behind it the same way)
            refused: list[int] = []
            while True:  # one round: any target neither covered nor tried at depth k
                todo_s = [n for n, st in self.reach.items()
                          if st.verdict is not Verdict.VIOLATED and n not in tried]
                todo_t = [t.id for t in self.table.transitions
                          if t.id not in self.fires and t.id not in tried]
                if not todo_s and not todo_t:
                    break
                target = z3.Or(*[u.configs[k].state == sid[n] for n in todo_s],
                               *[u.steps[k - 1].fired == tid[n] for n in todo_t], self.z3ctx)
                blocks = [u.steps[i].fired != r for r in refused for i in range(k)]
                res, why = timed_check(self.solver, self.options, *u.until(k), *blocks,
                                       target)
                if res == z3.unknown:
                    for n in todo_s:
                        self.reach[n].how = f"solver: {why}"
                    break
                if res != z3.sat:
                    if refused:
                        ids = ", ".join(self.table.transitions[r].id for r in refused)
                        why = (f"every {k}-tick trace z3 finds to it fires {ids} where the "
                               "float replay does not")
                        for n in todo_s:
                            self.reach[n].how = why
                        for n in todo_s + todo_t:
                            self.unconfirmed_at.setdefault(n, {})[k] = why
                    else:
                        for n in todo_s + todo_t:
                            self.unsat_at.setdefault(n, set()).add(k)
                    break
                # the model (and the target) stay referenced until the next round: z3
                # recycles the ids of freed terms, and the ids decide its tie-breaks
                m = self.solver.model()
                name, refuse = self._reach_model(k, u, m, todo_s)
                tried.add(name)
                if refuse is not None and refuse not in refused:
                    refused.append(refuse)
        # shared by every reach result: counted once, in the group time
        self.timing["reachability"] = time.perf_counter() - t0

    def _reach_model(self, k: int, u: Unrolling, m: z3.ModelRef, todo_s: list[str]
                     ) -> tuple[str, int | None]:
        """Replay the trace of a model of the round at depth ``k`` and cover what it
        reaches; the name of the target the round tried and, when no replay
        confirms the trace, the index of the transition the model fires at the
        first tick where the replay leaves it even after repairing boundary readings
        (``None`` if that tick is a stay in the model)."""
        states = u.model_states(m, k)
        fired = m.eval(u.steps[k - 1].fired, model_completion=True).as_long()
        name = states[-1] if states[-1] in todo_s else self.table.transitions[fired].id
        ins = u.trace_inputs(m, k)
        last_state, last_tr = states[-1], (self.table.transitions[fired].id
                                           if fired >= 0 else None)

        def ok(r: list[dict[str, Any]], e: str | None, n: int) -> bool:
            # a realisation under max_step may fire the last transition a tick
            # earlier: what counts is that the trace covers the round's target
            return e is None and len(r) == n and (
                r[-1]["state"] == last_state and r[-1]["transition"] == last_tr
                or name in {x["state"] for x in r} | {x["transition"] for x in r})

        info: dict[str, Any] = {}
        rows = confirm(self.table, ins, ok, states, options=self.options,
                       budget=REACH_REALISE_BUDGET, report=info)
        if rows is not None:
            self.witnesses.append(rows)
            self._cover(rows)
            return name, None
        why = (f"z3 reaches it in {k} ticks (states {states}) but the float replay did "
               "not confirm")
        if name in self.reach:
            self.reach[name].how = why
        self.unconfirmed_at.setdefault(name, {})[k] = why
        j = info.get("deviation", k)
        if j >= k:
            return name, None
        at = m.eval(u.steps[j].fired, model_completion=True).as_long()
        return name, (at if at >= 0 else None)

    def _cover(self, rows: list[dict[str, Any]]) -> None:
        """Every state a replayed trace visits and every transition it fires is covered
        (the trace's prefix up to there is the witness)."""
        for i, r in enumerate(rows):
            st = self.reach[r["state"]]
            if st.verdict is not Verdict.VIOLATED:
                st.verdict, st.witness = Verdict.VIOLATED, rows[:i + 1]
                st.how = f"reached in {i + 1} ticks"
            if r.get("transition") and r["transition"] not in self.fires:
                self.fires[r["transition"]] = rows[:i + 1]

    # -- invariants ------------------------------------------------------------------

    def run(self) -> None:
        """Reachability, then induction over the candidate set, then BMC refutation."""
        t = self.table
        self.run_reachability()
        table_props = [invariant_prop(t, inv) for inv in t.invariants]
        ranges = [range_prop(t, r) for r in t.registers if r.lo is not None or r.hi is not None]
        unreached = [st.prop for st in self.reach.values() if st.verdict is not Verdict.VIOLATED]
        cands = ranges + table_props + unreached + aux_props(t) + box_props(t, self.boxes)
        t0 = time.perf_counter()
        proved = houdini(t, self.options, self.z3ctx, cands, self.notes)
        self.timing["induction"] = time.perf_counter() - t0
        self.proved = list(proved)
        proved_ids = {p.id for p in proved}
        for p in ranges + table_props:
            st = PropStatus(p)
            self.props[p.id] = st
            if p.id in proved_ids:
                st.verdict, st.how = Verdict.PROVED, "1-inductive (with the other proved lemmas)"
        for p in unreached:
            st = self.reach[p.id.split(".", 1)[1]]
            if p.id in proved_ids:
                st.verdict, st.how = Verdict.PROVED, "unreachable: proved by induction"
        # the rest: BMC for a counterexample, then k-induction
        t0 = time.perf_counter()
        rest = ranges + table_props
        for n, p in enumerate(rest):
            note("invariants (BMC, k-induction)", n, len(rest))
            st = self.props[p.id]
            if st.verdict is Verdict.PROVED:
                continue
            t1 = time.perf_counter()
            self._refute_or_induct(st)
            st.seconds = time.perf_counter() - t1
        self.timing["refutation"] = time.perf_counter() - t0

    def _refute_or_induct(self, st: PropStatus) -> None:
        """A replayed counterexample of ``st.prop`` within the BMC depth, else a proof
        by k-induction (with the properties proved so far), else ``unknown``."""
        p = st.prop

        def target(k: int, u: Unrolling) -> z3.BoolRef:
            term = z3.Not(p.build(self.enc, u.configs[k], u.ticks[k - 1],
                                  u.steps[k - 1].outputs))
            u.flush()
            return term

        def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
            return err is None and len(rows) == k and p.holds(rows[-1]) is False

        # the base case of k-induction first (BMC to depth k), then k-induction, and
        # the deeper BMC only for what it does not prove: a true invariant costs no
        # deep unrolling, where z3's nonlinear queries grow fastest
        def refuted(verdict: Verdict | None, rows: list[dict[str, Any]] | None) -> bool:
            if verdict is Verdict.VIOLATED:
                st.verdict, st.witness = Verdict.VIOLATED, rows
                st.how = f"counterexample in {len(rows or [])} ticks"
            return verdict is Verdict.VIOLATED

        shallow = min(self.options.induction, self.options.depth)
        verdict, rows, reason = self.find(target, shallow, accept)
        if refuted(verdict, rows):
            return
        if verdict is None:
            k, why = k_induction(self.table, self.options, self.z3ctx, p, self.proved)
            if k is not None and k <= shallow:
                st.verdict, st.how = Verdict.PROVED, f"{k}-inductive (simple paths)"
                self.proved.append(p)
                return
        else:
            # a trace z3 found, or a query it gave up on, within the base depth: no
            # induction may rest on that base case
            why = f"base case not established within {shallow} ticks"
        if shallow < self.options.depth and not reason.startswith("solver:"):
            verdict, rows, deeper = self.find(target, self.options.depth, accept,
                                              start=shallow + 1)
            if refuted(verdict, rows):
                return
            reason = deeper or reason
        st.how = (reason + "; " if reason else "") + \
            f"no counterexample within {self.options.depth} ticks; {why}"

    # -- for other checks ------------------------------------------------------------

    def frame(self, tag: str) -> Frame:
        """A configuration over-approximating every configuration the engine can be in
        before a tick: the initial one, or a post-tick one satisfying every proved
        property (a sound over-approximation of the reachable set)."""
        enc = Encoder(self.table, self.options, prefix=f"{tag}.", z3ctx=self.z3ctx)
        s = new_solver(self.options, self.z3ctx)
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
    """See :meth:`Analysis.frame`; add ``enc.ctx.side`` before checking (:meth:`flush`)."""

    enc: Encoder
    solver: z3.Solver
    config: Config
    prev: Tick
    outputs: dict[str, z3.ArithRef]
    _n: int = field(default=0, init=False)

    def flush(self) -> None:
        self.solver.add(*self.enc.ctx.side[self._n:])
        self._n = len(self.enc.ctx.side)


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
                              f"state {name}: not reached within {an.options.depth} ticks "
                              f"and not proved unreachable ({st.how or 'no witness'})",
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
