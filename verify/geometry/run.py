"""One geometry check of a table (:class:`Run`) and how an obligation becomes a
:class:`verify.results.Result`: a z3 witness is confirmed in plain floats near where z3
put it (:meth:`Run.probe`) and, unless ``replay=False``, run in the simulator.

The obligations themselves are functions of a :class:`Run`: :mod:`.arcs` (tangency,
switch, steering limit), :mod:`.clearance` (the swept body), :mod:`.at_f` (the end at F),
:mod:`.boundary` (the feasibility boundary).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import z3

from baliza.verify.geometry.floats import Floats, Quantities
from baliza.verify.geometry.replay import simulate
from baliza.verify.geometry.spec import Spec
from baliza.verify.geometry.symbolic import Budget, Outcome
from baliza.verify.results import Location, Result, Verdict


def location(loc: Any) -> Location:
    """The :class:`Location` of a table element's source position."""
    return Location.of(loc)


class Run:
    """The state shared by the obligations of one table: its spec, the per-query budget,
    the float evaluator, the z3 context of every term and query of the check, and whether
    ``geometry.tangent`` was proved (the clearance queries then use the tangency)."""

    def __init__(self, sp: Spec, budget: Budget, replay: bool, z3ctx: z3.Context) -> None:
        self.sp = sp
        self.z3ctx = z3ctx
        self.budget = budget
        self.replay = replay
        self.fl = Floats(sp)
        self.eps = sp.cfg.rel_tol
        self.tan_max = math.tan(sp.theta_max)
        self.tangent_proved = False

    def probe(self, d: float, p: float, confirm: Callable[[Quantities], bool],
              with_switch: bool = False) -> Quantities | None:
        """The witness itself or a nearby point in the domain that the float replay confirms."""
        sp = self.sp
        cands = [(d, p)]
        for step in (1e-9, 1e-6, 1e-3, 0.1, 1.0, 5.0):
            for sd in (0, 1, -1):
                for sq in (0, 1, -1):
                    if sd or sq:
                        cands.append((d + sd * step, p + sq * step))
        for dd, pp in cands:
            dd = min(max(dd, sp.d_lo), sp.d_hi)
            pp = min(max(pp, sp.p_lo), sp.p_hi)
            q = self.fl.at(dd, pp, with_switch=with_switch)
            if q.error is None and confirm(q):
                return q
        return None

    def simulate(self, d: float, p: float) -> dict[str, Any]:
        """The closed-loop run at ``(d, p)`` (:func:`.replay.simulate`), unless ``replay=False``."""
        return simulate(self.sp, d, p) if self.replay else {"outcome": "skipped (replay=False)"}

    def result(self, rid: str, loc: Location | None, out: Outcome, *, proved_msg: str,
               violated_msg: Callable[[Quantities], str], confirm: Callable[[Quantities], bool],
               extra: Mapping[str, Any] | None = None, severity: str = "error",
               reason: str | None = None, predicted: str = "") -> Result:
        """The result of one obligation from its query's outcome: a violation only with a
        witness the float replay confirms (``confirm``), else ``unknown``."""
        details: dict[str, Any] = {"solver": out.reason, **(extra or {})}
        if reason is not None:
            return Result(rid, _kind(rid), Verdict.UNKNOWN, loc,
                          f"the translation is not exact here: {reason}", severity=severity,
                          seconds=out.seconds, details=details)
        kind = _kind(rid)
        if out.verdict is Verdict.PROVED:
            return Result(rid, kind, Verdict.PROVED, loc, proved_msg, severity=severity,
                          seconds=out.seconds, details=details)
        if out.verdict is Verdict.UNKNOWN:
            return Result(rid, kind, Verdict.UNKNOWN, loc,
                          f"not decided: {out.reason}", severity=severity, seconds=out.seconds,
                          details=details)
        m = out.model or {}
        q = self.probe(m.get("d", math.nan), m.get("p", math.nan), confirm,
                       with_switch=rid == "geometry.switch")
        if q is None:
            return Result(rid, kind, Verdict.UNKNOWN, loc,
                          "z3 found a witness, but the plain-float replay does not confirm it "
                          f"(z3 values {m})", severity=severity, seconds=out.seconds,
                          details=details)
        witness = {**q.summary(), "z3": m}
        details["geometry_says"] = predicted
        details["simulated"] = self.simulate(q.d, q.p)
        return Result(rid, kind, Verdict.VIOLATED, loc, violated_msg(q), witness=witness,
                      severity=severity, seconds=out.seconds, details=details)


def _kind(rid: str) -> str:
    parts = rid.split(".")
    return ".".join(parts[:3]) if parts[1] == "clear" else ".".join(parts[:2])


def unknown(rid: str, loc: Location | None, why: str, severity: str = "error") -> Result:
    """An obligation the geometry cannot decide (e.g. an untranslatable expression)."""
    return Result(rid, _kind(rid), Verdict.UNKNOWN, loc, f"the geometry cannot decide this: {why}",
                  severity=severity)
