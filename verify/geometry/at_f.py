"""``geometry.clear.rear-car.at-F``: the gap between the rear bumper and the rear car at
the end ``F`` of the ideal S, with where the table's step-4 stop (an arc-2 exit reading
SR3) cuts arc 2 before it, located in floats.
"""

from __future__ import annotations

import math
from typing import Any

from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.verify.geometry import plane
from baliza.verify.geometry.floats import Quantities, admits, first
from baliza.verify.geometry.run import Run, location, unknown
from baliza.verify.geometry.symbolic import check, make_sym, validity
from baliza.verify.results import Result
from baliza.verify.solver.angles import Unsupported
from baliza.verify.solver.numerals import rational


def at_f(run: Run) -> Result:
    """The result ``geometry.clear.rear-car.at-F`` (severity ``warning``)."""
    sp = run.sp
    rid = "geometry.clear.rear-car.at-F"
    loc = location(sp.arc2.loc)
    try:
        sy = make_sym(sp, "atF", run.z3ctx)
    except Unsupported as exc:
        return unknown(rid, loc, str(exc), "warning")
    b, xf = rational(sp.b, sy.z3ctx), rational(sp.x_front, sy.z3ctx)
    gap = (-sy.q - b) - (xf - sy.p)  # F = (-q, -h); the rear car's front at x_front - p
    why = validity(sy, [sy.admitted], run.budget)
    out = check(sy.z3ctx, [*sy.domain, *sy.tr.side_defined, sy.admitted, gap <= 0],
                run.budget, {"d": sy.d, "p": sy.p})
    stop = _stop_samples(run)

    def gap_f(q: Quantities) -> float:
        return (-q.length - sp.b) - (sp.x_front - q.p)

    samples = []
    for frac in (0.15, 0.40):
        dd = frac * sp.W
        ps = first(admits(run.fl, dd), sp.p_lo, sp.p_hi)
        if ps is not None:
            qq = run.fl.at(dd, ps, with_switch=False)
            samples.append({"d": dd, "p": ps, "q": qq.length, "gap_mm": gap_f(qq)})
    ex = (f" (e.g. {samples[0]['gap_mm']:.1f} mm at d={samples[0]['d']:.1f} mm, "
          f"p={samples[0]['p']:.1f} mm)") if samples else ""

    def vmsg(q: Quantities) -> str:
        what = ("exactly the rear car's front bumper" if abs(gap_f(q)) < 1e-6
                else f"beyond the rear car's front bumper at x = {sp.x_front - q.p:.1f} mm")
        return (f"at F (d={q.d:.1f} mm, p={q.p:.1f} mm, planned length "
                f"{sp.planned} = {q.length:.1f} mm) the rear bumper is at "
                f"x = {-q.length - sp.b:.1f} mm, {what} "
                f"(gap {gap_f(q):.1f} mm): with the rear bumpers level at I "
                "(docs/conventions.md) "
                "the ideal S ends in contact with the rear car; the table's step-4 stop "
                "ends arc 2 before F")

    return run.result(
        rid, loc, out,
        proved_msg=("at F = (-" + sp.planned + ", -(W+d)) the rear bumper keeps a positive gap "
                    f"{sp.gap} - {sp.planned} - b - x_front to the rear car for every admitted "
                    "(d, p)" + ex),
        violated_msg=vmsg, reason=why,
        confirm=lambda q: q.admitted and gap_f(q) <= 0, severity="warning",
        extra={"front_gap_at_F": "q - L + b + x_front", "kerb_gap_at_F": sp.cfg.kerb_gap,
               "rear_gap_at_F": "p - q - b - x_front", "samples": samples,
               "step4_stop": stop},
        predicted="touches the rear car at F",
    )


def _stop_samples(run: Run) -> list[dict[str, Any]]:
    """Where the table's arc-2 exit (e.g. SR3 <= s) fires on the ideal arc 2, in floats."""
    sp = run.sp
    out = []
    for frac in (0.15, 0.25, 0.40):
        d = frac * sp.W
        ps = first(admits(run.fl, d), sp.p_lo, sp.p_hi)
        if ps is None:
            continue
        q = run.fl.at(d, ps, with_switch=False)
        st = _step4_stop(run, q)
        if st is not None:
            out.append(st)
    return out


def _ray(lay: plane.Layout, x: float, y: float, dx: float, dy: float,
         rng: float = 4000.0) -> float:
    import shapely

    seg = shapely.LineString([(x, y), (x + dx * rng, y + dy * rng)])
    best = math.inf
    for name in plane.OBSTACLES:
        inter = seg.intersection(lay.polygon(name))
        if not inter.is_empty:
            best = min(best, shapely.Point(x, y).distance(inter))
    return best


def _step4_stop(run: Run, q: Quantities) -> dict[str, Any] | None:
    """Heading at which the arc-2 exit guard first holds (reading only SR3) on the ideal arc 2."""
    sp = run.sp
    guards = [t for t in sp.stops if t.guard.names() & {i.name for i in sp.table.inputs} <= {"SR3"}]
    if not guards or not math.isfinite(q.gamma):
        return None
    fs = [compile_scalar(t.guard) for t in guards]
    env = run.fl.env(q.d, q.p)
    lay, path = q.layout(sp), q.path()

    def fires(a: float) -> bool:
        x, y, ph = path.pose(2, a, lay)
        rb = (x - sp.b * math.cos(ph), y - sp.b * math.sin(ph))
        e = dict(env)
        e["SR3"] = _ray(lay, rb[0], rb[1], -math.cos(ph), -math.sin(ph))
        try:
            return any(bool(f(e)) for f in fs)
        except (EvalError, ArithmeticError, ValueError):
            return False

    n = 400
    prev = q.gamma
    if fires(prev):
        return {"d": q.d, "p": q.p, "stop_heading_deg": math.degrees(prev),
                "transition": guards[0].id}
    for i in range(1, n + 1):
        a = q.gamma * (1 - i / n)
        if fires(a):
            lo, hi = a, prev
            for _ in range(50):
                mid = (lo + hi) / 2
                if fires(mid):
                    lo = mid
                else:
                    hi = mid
            x, y, ph = path.pose(2, lo, lay)
            rear_gap = x - sp.b * math.cos(ph) - sp.W / 2 * math.sin(ph) - (sp.x_front - q.p)
            return {"d": q.d, "p": q.p, "transition": guards[0].id,
                    "stop_heading_deg": math.degrees(lo),
                    "rear_bumper_gap_mm": rear_gap,
                    "note": "the ideal arc 2 is cut here; step 5 then drives straight with this "
                            "heading (not modelled by the geometry)"}
        prev = a
    return None
