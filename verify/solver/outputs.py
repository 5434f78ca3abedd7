"""Declared output ranges: ``output.range.<STATE>.<output>``.

Every table declares the domain of its outputs (``outputs: speed: {range: [lo,
hi]}``, :class:`rules.model.OutputSpec`): what the actuators accept. For every
state and output, the state's expression must stay within the declared range
on every *post-tick* configuration in that state (what the engine commands
after every tick, :mod:`verify.solver.transition`).

``proved``
    no configuration of the sound over-approximation of the reachable set gives
    a value outside the range: one tick from :meth:`verify.solver.analysis.Analysis.frame`
    (the initial configuration or any configuration satisfying the properties
    proved by induction), the tick defined, and the proved properties assumed
    again after it (they hold at every post-tick configuration). In ``ARC1``, for
    example, the latched ``R >= R_min`` bounds ``-atan(l / R)`` by
    ``[-theta_max, theta_max]``.
``violated``
    a trace from the initial state, found by bounded model checking and replayed
    on :class:`fsm.engine.TableController` in floats, whose last tick commands a
    value outside the range in that state.
``unknown``
    possible in the over-approximation but no replayed trace within the BMC
    bound (or the solver's budget ran out): the reason says which.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import z3

from baliza.rules.model import OUTPUTS, Table
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.numerals import model_value
from baliza.verify.solver.options import timed_check
from baliza.verify.solver.transition import Encoder, Unrolling


def output_range_results(table: Table, an: Analysis) -> list[Result]:
    """One ``output.range`` result per (state, output) with a declared range
    (``an`` must have run)."""
    specs = {}
    for o in OUTPUTS:
        try:
            specs[o] = table.output(o)
        except KeyError:
            continue
    if not specs:
        return []
    fr = an.frame("o")
    enc = fr.enc
    x = enc.tick("now")
    c2 = enc.config("next")
    step = enc.step(fr.config, x, c2)
    fr.solver.add(*step.relation, step.defined, *an.facts(enc, c2, x, step.outputs))
    fr.flush()
    out: list[Result] = []
    for s in table.states:
        for o, spec in specs.items():
            t0 = time.perf_counter()
            rid = f"output.range.{s.name}.{o}"
            loc = Location.of(s.output_locs.get(o, s.loc))
            expr = s.outputs[o]
            what = (f"{o} of {s.name} = {expr} within the declared range "
                    f"[{spec.lo:g}, {spec.hi:g}]{' ' + spec.unit if spec.unit else ''}")
            lo, hi = _bound(table, enc, spec.lo), _bound(table, enc, spec.hi)
            fr.flush()
            v = step.outputs[o]
            r, why = timed_check(fr.solver, an.options, c2.state == enc.sid[s.name],
                                 z3.Not(z3.And(v >= lo, v <= hi)))
            if r == z3.unsat:
                out.append(Result(rid, "output.range", Verdict.PROVED, loc,
                                  f"{what}: proved on every reachable tick",
                                  seconds=time.perf_counter() - t0))
                continue
            point: dict[str, Any] | None = None
            if r == z3.sat:
                m = fr.solver.model()
                point = {"state": s.name,
                         "registers": {k: model_value(m, t) for k, t in c2.regs.items()},
                         "inputs": {k: model_value(m, t) for k, t in x.values.items()},
                         o: model_value(m, v)}
            verdict, rows, reason = _witness(table, an, s.name, o, spec.lo, spec.hi)
            dt = time.perf_counter() - t0
            if verdict is Verdict.VIOLATED and rows:
                got = rows[-1]["outputs"][o]
                out.append(Result(rid, "output.range", Verdict.VIOLATED, loc,
                                  f"{what}: violated, the engine commands {o} = {got:.6g} "
                                  f"after {len(rows)} ticks of this replayed trace",
                                  witness={"trace": rows}, seconds=dt))
                continue
            why = reason or (f"no trace within {an.options.depth} ticks reaches it"
                             if r == z3.sat else f"solver: {why}")
            out.append(Result(rid, "output.range", Verdict.UNKNOWN, loc,
                              f"{what}: possible in the over-approximated reachable set, not "
                              f"proved impossible; {why}", witness=point, seconds=dt))
    return out


def _bound(table: Table, enc: Encoder, value: float) -> z3.ArithRef:
    """The z3 term of a declared bound. The loader keeps the bound's float only; a
    bound equal to a table constant (or its negation, ``[-theta_max, theta_max]``)
    is that constant's term -- the same one the invariants read, enclosed when it
    is transcendental -- else the float, exactly."""
    for c in table.constants_decl:
        if c.value == value:
            return enc.ctx.const(c.name)
        if c.value == -value and value != 0:
            return -enc.ctx.const(c.name)
    return enc.real(value)


def _witness(table: Table, an: Analysis, state: str, o: str, lo: float, hi: float
             ) -> tuple[Verdict | None, list[dict[str, Any]] | None, str]:
    sid = an.enc.sid[state]

    def target(k: int, u: Unrolling) -> z3.BoolRef:
        v = u.steps[k - 1].outputs[o]
        blo, bhi = _bound(table, an.enc, lo), _bound(table, an.enc, hi)
        an.solver.add(*an.enc.ctx.side[u._side:])
        u._side = len(an.enc.ctx.side)
        return z3.And(u.configs[k].state == sid, z3.Not(z3.And(v >= blo, v <= bhi)))

    def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
        if err is not None or len(rows) != k or rows[-1]["state"] != state:
            return False
        outs: Mapping[str, float] = rows[-1]["outputs"]
        val = outs.get(o, math.nan)
        return math.isfinite(val) and not lo <= val <= hi

    return an.find(target, an.options.depth, accept)
