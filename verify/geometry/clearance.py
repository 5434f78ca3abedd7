"""``geometry.clear.<obstacle>.arc<k>``: the body swept along the ideal arc ``k`` does not
overlap the front car, the rear car or the kerb (interiors; touching is not an overlap).

One obligation runs in stages: the encoding (:class:`_Encoding`: the body's pose on the
arc, the obstacle, the certificates and hints of docs/geometry.md), the queries
(:func:`_solve`: cheap certificates first, then the direct query with more and more
hints) and the report (:func:`_report`, with closed-form margins at sample points).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import z3

from baliza.rules.model import State
from baliza.verify.geometry import plane
from baliza.verify.geometry.floats import Quantities, admits, first
from baliza.verify.geometry.run import Run, location, unknown
from baliza.verify.geometry.symbolic import Outcome, Sym, check, make_sym, validity
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.angles import Unsupported
from baliza.verify.solver.numerals import rational

#: Share of the budget given to each certificate before the direct clearance query.
CERTIFICATE_SHARE = 0.1

_MODEL_NOTE = (
    "ideal arcs: arc 1 about O_I = (0, -r1) from I (heading 0) to the tangent heading gamma, "
    "arc 2 about O_F = (-p, -(W+d) + r2) from gamma down to heading 0 at F; the table's step-4 "
    "stop (SR3 <= s) ends arc 2 at or before F, so the driven arc 2 is a part of the ideal one "
    "and its clearance follows; overshoot of the discrete controller and step 5 are not modelled"
)


def clearance(run: Run, arc: int, obstacle: str) -> Result:
    """The result ``geometry.clear.<obstacle>.arc<arc>``."""
    sp = run.sp
    rid = f"geometry.clear.{obstacle}.arc{arc}"
    state = sp.arc1 if arc == 1 else sp.arc2
    loc = location(state.loc)
    try:
        sy = make_sym(sp, f"cl{arc}{obstacle}", run.z3ctx)
    except Unsupported as exc:
        return unknown(rid, loc, str(exc))
    enc = _Encoding(run, sy, arc, obstacle, rid)
    why = validity(sy, [sy.admitted], run.budget)
    out, method = _solve(run, enc)
    return _report(run, enc, rid, loc, state, out, method, why)


class _Encoding:
    """The z3 terms of one clearance query: the body at heading ``(s, c)`` on the arc, a
    body point ``(u, v)`` in its own frame, the obstacle, and the certificates.

    The stages run in the order of the terms' construction (``_pose``, the obstacle,
    ``_body``, the corner certificates); z3's term order, and with it the time a query
    takes within its budget, follows it. Every term stays referenced until the report.
    """

    inside: list[z3.BoolRef]

    def __init__(self, run: Run, sy: Sym, arc: int, obstacle: str, rid: str) -> None:
        self.run, self.sy, self.arc, self.obstacle = run, sy, arc, obstacle
        self.box_hints: list[z3.BoolRef] = []
        self.certs: list[tuple[str, z3.BoolRef, str]] = []
        self._pose(rid)
        if obstacle == "kerb":
            self.inside = [self.Y < self.kerb_y]
        else:
            self._car()
        self._body()
        if obstacle == "kerb":
            self._kerb_corners()
        else:
            self._separating_lines()

    def _pose(self, rid: str) -> None:
        """The arc's radius and centre, the reference on the arc and the body point in the
        plane (X, Y)."""
        sp, sy, arc = self.run.sp, self.sy, self.arc
        zc = sy.z3ctx
        W, self.L, self.b = rational(sp.W, zc), rational(sp.L, zc), rational(sp.b, zc)  # noqa: N806
        self.w = w = W / 2
        self.h = h = sy.h
        self.p = sy.p
        self.r = r = sy.r1 if arc == 1 else sy.r2
        s, c, u, v = (z3.Real(f"{rid}.{n}", zc) for n in ("s", "c", "u", "v"))
        self.s, self.c, self.u, self.v = s, c, u, v
        self.q = q = sy.q  # F = (-q, -h)
        if self.run.tangent_proved:
            self.sweep_end = s * (sy.r1 + sy.r2) <= q
        else:
            D = sy.tr.fresh("dist")  # noqa: N806
            sy.tr.add(z3.And(D >= 0, D * D == q * q + (sy.r1 + sy.r2 - h) ** 2))
            self.sweep_end = s * D <= q
        if arc == 1:
            self.ox, self.oy = z3.RealVal(0, zc), -r
            self.xr, self.yr = -r * s, -r + r * c
            self.rho2 = u * u + (v + r) ** 2
        else:
            self.ox, self.oy = -q, -h + r
            self.xr, self.yr = -q + r * s, -h + r - r * c
            self.rho2 = u * u + (v - r) ** 2
        self.X = self.xr + u * c - v * s
        self.Y = self.yr + u * s + v * c
        self.xf = rational(sp.x_front, zc)
        self.kerb_y = -h - w - rational(sp.cfg.kerb_gap, zc)
        # the centre is on the body's right (arc 1) / left (arc 2)
        self.sigma = 1 if arc == 1 else -1
        self.r_out2 = rational(max(sp.b, sp.L - sp.b) ** 2, zc) + (r + w) ** 2

    def _car(self) -> None:
        """A parked car's box, the body point inside it, the box hints and the two radial
        certificates."""
        X, Y, ox, oy, r, w = self.X, self.Y, self.ox, self.oy, self.r, self.w  # noqa: N806
        xf, p, L, h = self.xf, self.p, self.L, self.h  # noqa: N806
        front = self.obstacle == "front-car"
        self.x0 = x0 = xf if front else xf - p - L
        self.x1 = x1 = xf + L if front else xf - p
        self.y0, self.y1 = y0, y1 = -h - w, -h + w
        self.inside = [X > x0, X < x1, Y > y0, Y < y1]
        dx = z3.If(ox < x0, x0 - ox, z3.If(ox > x1, ox - x1, 0))
        dy = z3.If(oy < y0, y0 - oy, z3.If(oy > y1, oy - y1, 0))
        self.box_hints = [(X - ox) ** 2 >= dx * dx, (Y - oy) ** 2 >= dy * dy]  # implied (box)
        # certificate 1 (outer radial): every obstacle point is at least |dx, dy| from the
        # centre, every body point at most r_out from it
        self.certs.append(("outer radial separation",
                           z3.Or(r <= 0, dx * dx + dy * dy <= self.r_out2),
                           "every point of the obstacle is farther from the arc's centre than "
                           "every point of the body"))
        # certificate 2 (inner radial): in the frame turning with the body, body points have
        # sigma * V > r - W/2 while obstacle points have sigma * V <= A sin + B cos <= |A, B|
        sigma = self.sigma
        xs, ys = (x0, y1) if sigma == 1 else (x1, y0)
        ca, cb = -sigma * (xs - ox), sigma * (ys - oy)
        self.certs.append(("inner radial separation",
                           z3.Or(r <= w, ca * ca + cb * cb >= (r - w) ** 2),
                           "the obstacle's corner nearest the centre never reaches the body's "
                           "inner side, r - W/2 from the centre"))

    def _body(self) -> None:
        """The body on the arc, the radial hints and the body's extreme corners."""
        s, c, u, v, b, w = self.s, self.c, self.u, self.v, self.b, self.w
        X, Y, ox, oy, rho2 = self.X, self.Y, self.ox, self.oy, self.rho2  # noqa: N806
        # implied by the body parametrisation (docs/geometry.md, "hints")
        self.hints = [(X - ox) ** 2 + (Y - oy) ** 2 == rho2, rho2 <= self.r_out2]
        self.on_arc = [s * s + c * c == 1, s >= 0, c >= 0, self.sweep_end, self.r > 0]
        self.body = [*self.on_arc, u > -b, u < self.L - b, v > -w, v < w]
        # certificate 3 (extreme corner): for heading in [0, 90 deg] the body's extreme points
        # are corners: min x = x_ref - b cos - W/2 sin, min y = y_ref - b sin - W/2 cos, ...
        sp = self.run.sp
        lb = rational(sp.L - sp.b, self.sy.z3ctx)
        xr, yr = self.xr, self.yr
        self.ext = {"min_x": xr - b * c - w * s, "max_x": xr + lb * c + w * s,
                    "min_y": yr - b * s - w * c, "max_y": yr + lb * s + w * c}

    def _kerb_corners(self) -> None:
        """The kerb's certificates: the lowest corner at M (arc 1), along the whole arc."""
        sy, r, w, b, q, h = self.sy, self.r, self.w, self.b, self.q, self.h
        kerb_y = self.kerb_y
        if self.arc == 1 and self.run.tangent_proved:
            # on arc 1 the lowest corner's y, -r + (r - W/2) cos a - b sin a, decreases with a
            # (r >= W/2): its minimum is at the switch heading gamma
            sg, cg = q / (sy.r1 + sy.r2), (sy.r1 + sy.r2 - h) / (sy.r1 + sy.r2)
            self.certs.append(("lowest corner at M",
                               z3.Or(r < w, -r + (r - w) * cg - b * sg < kerb_y),
                               "the body's lowest corner descends monotonically along arc 1 "
                               "and is still above the kerb at M"))
        self.certs.append(("lowest corner", z3.And(*self.on_arc, self.ext["min_y"] < kerb_y),
                           "the body's lowest corner stays above the kerb along the whole arc"))

    def _separating_lines(self) -> None:
        """A car's certificates: an axis-parallel line the body's extreme corner never
        crosses."""
        ext, x0, x1, y0, y1 = self.ext, self.x0, self.x1, self.y0, self.y1
        for key, side, cond in (("min_x", "right of the obstacle", ext["min_x"] < x1),
                                ("max_x", "left of the obstacle", ext["max_x"] > x0),
                                ("min_y", "above the obstacle", ext["min_y"] < y1),
                                ("max_y", "below the obstacle", ext["max_y"] > y0)):
            self.certs.append((f"separating line ({key})", z3.And(*self.on_arc, cond),
                               f"the body stays {side} along the whole arc"))


def _solve(run: Run, enc: _Encoding) -> tuple[Outcome, str]:
    """The outcome and the method that decided it: the first certificate proved within
    its share of the budget, else the direct query, then with the radial hints, then with
    the box hints too, until one is decided."""
    sy = enc.sy
    method = "direct"
    out: Outcome | None = None
    spent = 0.0
    for cname, fails, cwhy in enc.certs:
        co = check(sy.z3ctx, [*sy.domain, *sy.tr.side_defined, sy.admitted, fails],
                   run.budget.share(CERTIFICATE_SHARE), {"d": sy.d, "p": sy.p})
        spent += co.seconds
        if co.verdict is Verdict.PROVED:
            out = replace(co, reason=f"z3: {cname} -- {cwhy}", seconds=spent)
            method = cname
            break
    watch = {"d": sy.d, "p": sy.p, "sin_heading": enc.s, "u": enc.u, "v": enc.v}
    direct = [*sy.domain, *sy.tr.side_defined, sy.admitted, *enc.body, *enc.inside]
    attempts = [("direct", []), ("direct with radial hints", enc.hints)]
    if enc.box_hints:
        attempts.append(("direct with radial and box hints", [*enc.hints, *enc.box_hints]))
    for aname, extra_hints in attempts:
        if out is not None and out.verdict is not Verdict.UNKNOWN:
            break
        o = check(sy.z3ctx, [*direct, *extra_hints], run.budget, watch)
        spent += o.seconds
        out = replace(o, seconds=spent)
        method = aname
    assert out is not None
    return out, method


def _report(run: Run, enc: _Encoding, rid: str, loc: Location, state: State, out: Outcome,
            method: str, why: str | None) -> Result:
    """The result, a witness confirmed by the exact float decision of the overlap."""
    sp, fl, arc, obstacle = run.sp, run.fl, enc.arc, enc.obstacle

    def confirm(q: Quantities) -> bool:
        if not q.admitted:
            return False
        ok, info = fl.clear(q)
        key = f"{obstacle}.arc{arc}"
        return bool(info.get(key, {}).get("overlap", False)) or "error" in info

    name = obstacle.replace("-", " ")

    def vmsg(q: Quantities) -> str:
        _, info = fl.clear(q)
        if "error" in info:
            # confirm() accepts a witness whose ideal arcs are not defined (a steer of the
            # wrong sign or zero: r = inf, gamma = nan); there is no sweep to measure
            return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm (admitted by the start guard) "
                    f"{info['error']} (steer {math.degrees(q.steer1):.2f} deg, "
                    f"{math.degrees(q.steer2):.2f} deg): nothing shows the body clears the "
                    f"{name} along arc {arc}")
        lay, path = q.layout(sp), q.path()
        sw = plane.sweep(lay, path, arc, obstacle)
        at = "" if sw.first_deg is None else f" from heading {sw.first_deg:.2f} deg"
        return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm (admitted by the start guard) the body "
                f"overlaps the {name} during arc {arc}{at} (overlap area up to "
                f"{sw.area:.0f} mm^2)")

    margin_note = _margin_samples(run, arc, obstacle)
    return run.result(
        rid, loc, out,
        proved_msg=(f"for every admitted (d, p) the body swept along the ideal arc {arc} "
                    f"({state.name}) does not overlap the {name}"
                    + (" (touching allowed)" if margin_note.get("touches") else "")),
        violated_msg=vmsg, confirm=confirm, reason=why,
        extra={"method": method, "model": _MODEL_NOTE, **margin_note},
        predicted=f"collides with the {name} on arc {arc}",
    )


def _margin_samples(run: Run, arc: int, obstacle: str) -> dict[str, Any]:
    """Closed-form margins at a few admitted sample points (documentation of the derivation)."""
    sp = run.sp
    rows = []
    touches = False
    for frac in (0.15, 0.25, 0.40):
        d = frac * sp.W
        ps = first(admits(run.fl, d), sp.p_lo, sp.p_hi)
        if ps is None:
            continue
        for p in (ps, sp.p_hi):
            q = run.fl.at(d, p, with_switch=False)
            if q.error or not math.isfinite(q.gamma):
                continue
            m = plane.closed_form(q.layout(sp), q.path())[f"{obstacle}.arc{arc}"]
            touches = touches or abs(m.value) < 1e-6
            rows.append({"d": d, "p": p, "margin_mm": m.value, "exact": m.exact})
    key = f"{obstacle}.arc{arc}"
    formula = ""
    if rows:
        q = run.fl.at(rows[0]["d"], rows[0]["p"], with_switch=False)
        formula = plane.closed_form(q.layout(sp), q.path())[key].formula
    return {"closed_form": formula, "margins": rows, "touches": touches}
