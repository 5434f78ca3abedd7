"""Partial operations on reachable ticks: division by zero, ``sqrt`` of a negative,
``asin``/``acos`` outside [-1, 1], and state outputs reading a missing input.

Every partial operation the engine evaluates on a tick -- in the guard of every
transition it tries (in priority order, with short-circuit ``and``/``or``), in
the assignments of the transition that fires, and in the outputs of the state
entered -- gives one obligation (:class:`verify.solver.encode.Obligation`).

``proved``
    the obligation holds on every configuration of the sound over-approximation
    of the reachable set (:meth:`verify.solver.analysis.Analysis.frame`: the initial
    configuration, or any configuration satisfying the properties proved by
    induction -- e.g. in ``ARC1`` the table's ``R >= R_min`` and the latched
    relation ``R == ((W + d)**2 + p**2) / (4 * (W + d))``, which make
    ``atan(l / R)`` and ``asin(p / (2 * R))`` defined).
``violated``
    a trace from the initial state on which the reference engine
    (:class:`fsm.engine.TableController`) raises at that element, found by BMC and
    replayed.
``unknown``
    possible in the over-approximation but no trace within the BMC bound (the
    proved invariants are too weak to decide), or the solver gave up.
"""

from __future__ import annotations

import time
from typing import Any

import z3

from baliza.rules.model import Table
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.numerals import model_value
from baliza.verify.solver.options import timed_check
from baliza.verify.solver.transition import StepObligation, Unrolling

KINDS = {"division": "partial.division", "sqrt": "partial.sqrt", "asin": "partial.asin",
         "acos": "partial.acos", "missing reading": "partial.missing"}

WHAT = {"division": "division by zero", "sqrt": "square root of a negative number",
        "asin": "asin of a value outside [-1, 1]", "acos": "acos of a value outside [-1, 1]",
        "missing reading": "an output reads an input that has no reading"}


def partial_results(table: Table, an: Analysis) -> list[Result]:
    """One result per partial-operation obligation of a tick (``an`` must have run)."""
    fr = an.frame("p")
    enc = fr.enc
    x = enc.tick("now")
    c2 = enc.config("next")
    step = enc.step(fr.config, x, c2)
    fr.solver.add(*step.relation)
    fr.flush()
    out: list[Result] = []
    counts: dict[str, int] = {}
    for i, so in enumerate(step.obligations):
        t0 = time.perf_counter()
        key = f"{so.element}.{so.ob.op}"
        counts[key] = counts.get(key, 0) + 1
        rid = (f"partial.{so.ob.op.replace(' ', '-')}.{so.element.replace(' ', '.')}"
               f".{counts[key]}")
        kind = KINDS[so.ob.op]
        loc = Location.of(so.ob.expr.loc)
        what = f"{WHAT[so.ob.op]} in '{so.ob.expr}' ({so.element})"
        r, why_unknown = timed_check(fr.solver, an.options, so.ob.when, z3.Not(so.ob.ok))
        if r == z3.unsat:
            out.append(Result(rid, kind, Verdict.PROVED, loc, f"no {what} on any reachable tick",
                              seconds=time.perf_counter() - t0))
            continue
        point: dict[str, Any] | None = None
        if r == z3.sat:
            m = fr.solver.model()
            point = {"state": so.state,
                     "registers": {k: model_value(m, v) for k, v in fr.config.regs.items()},
                     "inputs": {k: model_value(m, v) for k, v in x.values.items()}}
        verdict, rows, reason = _witness(an, i, so)
        dt = time.perf_counter() - t0
        if verdict is Verdict.VIOLATED:
            out.append(Result(rid, kind, Verdict.VIOLATED, loc,
                              f"{what}: the engine fails after {len(rows or [])} ticks of this "
                              "replayed trace", witness={"trace": rows}, seconds=dt))
        else:
            why = reason or (f"no trace within {an.options.depth} ticks reaches it"
                             if r == z3.sat else f"solver: {why_unknown}")
            out.append(Result(rid, kind, Verdict.UNKNOWN, loc,
                              f"{what}: possible in the over-approximated reachable set, not "
                              f"proved impossible; {why}", witness=point, seconds=dt))
    return out


def _witness(an: Analysis, index: int, so: StepObligation) -> tuple[Verdict | None,
                                                                     list[dict[str, Any]] | None,
                                                                     str]:
    def target(k: int, u: Unrolling) -> z3.BoolRef:
        ob = u.steps[k - 1].obligations[index].ob
        return z3.And(ob.when, z3.Not(ob.ok))

    element = so.element

    def accept(rows: list[dict[str, Any]], err: str | None, k: int) -> bool:
        return err is not None and len(rows) == k and rows[-1].get("error", "").startswith(
            element)

    return an.find(target, an.options.depth, accept, defined_last=False)
