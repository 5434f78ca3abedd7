"""Obligations on the two arcs themselves: ``geometry.tangent`` (the arcs turn the right
way and their circles are tangent), ``geometry.switch`` (arc 1 ends at ``M``) and
``geometry.steer-limit`` with its converse (the start guard is exactly the steering limit).
"""

from __future__ import annotations

import math
from dataclasses import replace

import z3

from baliza.verify.geometry.floats import Quantities
from baliza.verify.geometry.run import Run, location, unknown
from baliza.verify.geometry.symbolic import check, make_sym, validity
from baliza.verify.results import Result, Verdict
from baliza.verify.solver.angles import Ang, Unsupported
from baliza.verify.solver.numerals import rational


def tangent(run: Run) -> Result:
    sp = run.sp
    rid = "geometry.tangent"
    loc = location(sp.arc1.output_locs.get("steer", sp.arc1.loc))
    try:
        sy = make_sym(sp, "tan", run.z3ctx)
    except Unsupported as exc:
        return unknown(rid, loc, str(exc))
    h, q, r1, r2 = sy.h, sy.q, sy.r1, sy.r2
    D2 = q * q + (r1 + r2 - h) ** 2  # noqa: N806
    S2 = (r1 + r2) ** 2  # noqa: N806
    eps = rational(run.eps, sy.z3ctx)
    bad = z3.Or(sy.t1 >= 0, sy.t2 <= 0, D2 - S2 > eps * S2, S2 - D2 > eps * S2)
    why = validity(sy, [sy.admitted], run.budget)
    out = check(sy.z3ctx, [*sy.domain, *sy.tr.side_defined, sy.admitted, bad], run.budget,
                {"d": sy.d, "p": sy.p})

    def err(q: Quantities) -> float:
        h_ = sp.W + q.d
        s = q.r1 + q.r2
        return abs(q.length**2 + (s - h_) ** 2 - s * s) / (s * s)

    def confirm(q: Quantities) -> bool:
        return q.admitted and (not (q.steer1 < 0 < q.steer2) or err(q) > run.eps)

    def vmsg(q: Quantities) -> str:
        if not q.steer1 < 0 < q.steer2:
            return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm the arcs do not turn right then left "
                    f"(steer {math.degrees(q.steer1):.2f} deg, "
                    f"{math.degrees(q.steer2):.2f} deg)")
        h_ = sp.W + q.d
        dist = math.hypot(q.length, q.r1 + q.r2 - h_)
        return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm the arcs' circles are not tangent: "
                f"|O_I O_F| = {dist:.2f} mm but r1 + r2 = {q.r1 + q.r2:.2f} mm "
                f"(r1 = {q.r1:.2f}, r2 = {q.r2:.2f}, Eq. 5 R = {q.R_eq5:.2f}, planned length "
                f"q = {q.length:.2f}); the S does not end at F = (-q, -(W+d)) with heading 0")

    res = run.result(
        rid, loc, out,
        proved_msg=("for every admitted (d, p) arc 1 turns right and arc 2 left, and their "
                    "circles (through I and through F) are tangent: |O_I O_F| = r1 + r2, so "
                    f"the S ends at F = (-{sp.planned}, -(W+d)) with heading 0"),
        violated_msg=vmsg, confirm=confirm, reason=why,
        extra={"r1": str(r1), "r2": str(r2), "rel_tol": run.eps,
               "path": [x.id for x in sp.path], "planned": sp.planned,
               "arcs": [sp.arc1.name, sp.arc2.name]},
        predicted="the S-path misses F",
    )
    run.tangent_proved = res.verdict is Verdict.PROVED
    return res


def switch(run: Run) -> Result:
    sp = run.sp
    rid = "geometry.switch"
    if not sp.exits:
        return unknown(rid, location(sp.arc1.loc),
                       f"no transition leads from {sp.arc1.name} to {sp.arc2.name}")
    loc = location(sp.exits[0].guard_loc)
    try:
        sy = make_sym(sp, "sw", run.z3ctx)
        hd = sy.tr.angle_var("sw.heading")
        s, c = hd.s, hd.c
        env = dict(sy.env)
        env["heading"] = Ang(s, c)  # the radian only where the guard needs it
        if any("odometer" in x.guard.names() for x in sp.exits):
            # ideal odometer on arc 1: it decreases by the arc length r1 * heading
            assert hd.rad is not None
            env["odometer"] = sy.odo_I - sy.r1 * hd.rad
            env["heading"] = hd
        ex = z3.Or(*[sy.tr.bool(x.guard, env) for x in sp.exits])
    except Unsupported as exc:
        return unknown(rid, loc, str(exc))
    h, q, r1, r2 = sy.h, sy.q, sy.r1, sy.r2
    D = sy.tr.fresh("dist")  # noqa: N806
    sy.tr.add(z3.And(D >= 0, D * D == q * q + (r1 + r2 - h) ** 2))
    unit = [s >= 0]
    eps = rational(run.eps, sy.z3ctx)
    base = [*sy.domain, *sy.tr.side_defined, sy.admitted, *unit, r1 + r2 - h > 0]
    why = validity(sy, [sy.admitted, *unit], run.budget)
    watch = {"d": sy.d, "p": sy.p, "sin_heading": s}
    early = check(sy.z3ctx, [*base, s * D <= q * (1 - eps), ex], run.budget, watch)
    late = check(sy.z3ctx, [*base, s * D >= q * (1 + eps), z3.Not(ex)], run.budget, watch)
    out = early if early.verdict is not Verdict.PROVED else late
    which = "early" if out is early else "late"
    out = replace(out, seconds=early.seconds + late.seconds)

    def confirm(q: Quantities) -> bool:
        if not q.admitted or not math.isfinite(q.gamma):
            return False
        if q.switch is None:
            return which == "late"
        tol = 1e-7
        return q.switch < q.gamma - tol if which == "early" else q.switch > q.gamma + tol

    def vmsg(q: Quantities) -> str:
        sw = ("never (within 90 deg)" if q.switch is None
              else f"{math.degrees(q.switch):.3f} deg")
        word = "before" if which == "early" else "after"
        return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm arc 1 ends {word} M: the exit guard first "
                f"holds at heading {sw}, the arcs are tangent at "
                f"{math.degrees(q.gamma):.3f} deg")

    return run.result(
        rid, loc, out,
        proved_msg=("for every admitted (d, p) the arc-1 exit guard first holds exactly at the "
                    f"tangent heading gamma (sin gamma = {sp.planned} / |O_I O_F|), i.e. at M"
                    + (" (the odometer on the ideal arc 1: odometer(I) - r1 * heading)"
                       if any("odometer" in x.guard.names() for x in sp.exits) else "")),
        violated_msg=vmsg, confirm=confirm, reason=why,
        extra={"early": early.reason, "late": late.reason, "rel_tol": run.eps,
               "exits": [x.id for x in sp.exits]},
        predicted="arc 1 switches off M",
    )


def steer_limit(run: Run) -> list[Result]:
    sp = run.sp
    loc = location(sp.start.guard_loc)
    rid, rid2 = "geometry.steer-limit", "geometry.steer-limit.converse"
    try:
        sy = make_sym(sp, "st", run.z3ctx)
    except Unsupported as exc:
        return [unknown(rid, loc, str(exc)), unknown(rid2, loc, str(exc), "warning")]
    T = rational(run.tan_max, sy.z3ctx)  # noqa: N806
    eps = rational(run.eps, sy.z3ctx)
    a1 = z3.If(sy.t1 >= 0, sy.t1, -sy.t1)
    a2 = z3.If(sy.t2 >= 0, sy.t2, -sy.t2)
    extra = {"tan_theta_max": run.tan_max, "theta_max_deg": math.degrees(sp.theta_max),
             "R_min": sp.l / run.tan_max, "rel_tol": run.eps,
             "encoding": "|steer| <= theta_max <=> |tan steer| <= tan(theta_max) "
                         "(tan(theta_max) evaluated in floats)",
             "guard": str(sp.start.guard)}
    watch = {"d": sy.d, "p": sy.p}
    why = validity(sy, [], run.budget)
    out = check(sy.z3ctx, [*sy.domain, *sy.tr.side_defined, sy.admitted,
                 z3.Or(a1 > T * (1 + eps), a2 > T * (1 + eps))], run.budget, watch)

    def over(q: Quantities) -> bool:
        return max(abs(q.steer1), abs(q.steer2)) > sp.theta_max

    r_a = run.result(
        rid, loc, out,
        proved_msg=(f"the start guard '{sp.start.guard}' implies that both arcs steer within "
                    f"+-{math.degrees(sp.theta_max):.3g} deg for every (d, p) in the domain"),
        violated_msg=lambda q: (
            f"the start guard admits d={q.d:.1f} mm, p={q.p:.1f} mm, where the arcs need "
            f"{max(abs(q.steer1), abs(q.steer2)) * 180 / math.pi:.3f} deg of steering "
            f"(limit {math.degrees(sp.theta_max):.3g} deg; arc radii {q.r1:.2f} and "
            f"{q.r2:.2f} mm, R_min = {sp.l / run.tan_max:.2f} mm)"),
        confirm=lambda q: q.admitted and over(q), extra=extra, reason=why,
        predicted="the arcs need more steering than the limit",
    )
    out2 = check(sy.z3ctx, [*sy.domain, *sy.tr.side_defined, z3.Not(sy.admitted),
                  a1 <= T * (1 - eps), a2 <= T * (1 - eps)], run.budget, watch)
    r_b = run.result(
        rid2, loc, out2,
        proved_msg=("conversely, every (d, p) whose arcs stay within the steering limit is "
                    "admitted by the start guard: the guard is exactly R >= R_min"),
        violated_msg=lambda q: (
            f"the start guard refuses d={q.d:.1f} mm, p={q.p:.1f} mm although the arcs need "
            f"only {max(abs(q.steer1), abs(q.steer2)) * 180 / math.pi:.3f} deg of steering"),
        confirm=lambda q: (not q.admitted) and not over(q), extra=extra, reason=why,
        severity="warning", predicted="a feasible start is refused",
    )
    return [r_a, r_b]
