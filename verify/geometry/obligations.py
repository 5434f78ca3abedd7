"""Geometry obligations of the S-shaped maneuver (Eq. 1 and Eq. 5 of the seed paper).

Everything is read from the rule table (one source of truth), through its
``maneuver`` roles:

* the **registers at I**: the assignments of the transitions on the nominal (shortest)
  path from the initial state to the start transition's source (``S1.gap-start``,
  ``S1.gap-found``, ``S2.stop``), run in order on the ideal readings
  (``SR1 = SF1 = W/2 + d``, ``heading = 0``, odometer 0 / p / p + L before / at /
  after the transition assigning the gap register, which is then set to the true ``p``);
* the **planned length** ``maneuver.length`` (default the gap): ``F = (-q, -(W + d))``;
* the **start guard** (``S3.go``: ``R >= R_min``), together with the negations
  of the guards of the same state that come before it (priority);
* the **arcs' steering** (``ARC1``: ``-atan(l/R)``, ``ARC2``: ``atan(l/R)``); the
  radius of an arc is ``l / tan|steer|`` (bicycle model, Eq. 3);
* the **arc-1 exit guard** (``S3.at-M``: ``heading - phi0 >= asin(p / (2R))``, or on the
  odometer, which decreases by ``r1 * heading`` along the ideal arc 1).

Obligations (each a :class:`verify.results.Result`, quantified over the domain
``d in [0.15 W, 0.40 W]``, ``p in [p_min, 2 L]`` that the start guard admits):

``geometry.tangent``
    the arcs turn the right way and the circles through ``I`` and ``F`` with the
    arcs' radii are tangent: ``|O_I O_F| = r1 + r2`` (then the S ends at ``F``
    with heading 0).
``geometry.switch``
    the arc-1 exit guard first holds at the tangent heading ``gamma`` (the
    heading at ``M``), neither before nor after.
``geometry.steer-limit`` / ``geometry.steer-limit.converse``
    the start guard implies ``|steer| <= theta_max`` on both arcs, and the
    converse (a start the steering allows is not refused).
``geometry.clear.<obstacle>.arc<k>``
    the body swept along arc ``k`` does not overlap the front car, the rear car or
    the kerb (interiors; touching is not an overlap).
``geometry.clear.rear-car.at-F``
    the gap between the rear bumper and the rear car at ``F``.
``geometry.boundary``
    the feasibility boundary ``p*(d)`` against the paper's "from p_min + 110 mm".

Proofs are z3 (nonlinear real arithmetic) with the trig eliminated exactly
(:class:`verify.solver.encode.Ctx` with ``exact_trig``); every witness is replayed in
plain floats with :func:`rules.evaluate.compile_scalar` and :mod:`verify.geometry.plane`,
and, unless ``replay=False``, in the closed-loop simulator.
"""

from __future__ import annotations

import math
import time
from typing import Any

import z3

from baliza.rules.model import Table
from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_GEOMETRY_RLIMIT
from baliza.verify.geometry import plane
from baliza.verify.geometry.arcs import steer_limit, switch, tangent
from baliza.verify.geometry.at_f import at_f
from baliza.verify.geometry.boundary import boundary_result
from baliza.verify.geometry.clearance import clearance
from baliza.verify.geometry.floats import Floats
from baliza.verify.geometry.run import Run
from baliza.verify.geometry.spec import GeometryConfig, GeometryUnavailable, read_spec
from baliza.verify.geometry.symbolic import Budget
from baliza.verify.results import Location, Result, Verdict


def maneuver_at(table: Table, d: float, p: float, *,
                config: GeometryConfig | None = None) -> dict[str, Any]:
    """The table's maneuver at one (d, p), in plain floats (the replay arithmetic).

    Parameters
    ----------
    table : Table
    d, p : float
        Lateral gap and gap length [mm].
    config : GeometryConfig, optional

    Returns
    -------
    dict
        ``R`` (the latched register), ``R_eq5`` (Eq. 5), ``R_min``, ``p_min`` [mm],
        ``admitted`` (start guard), ``steer1_deg``/``steer2_deg``, arc radii
        ``r1``/``r2`` [mm], ``gamma_deg`` (tangent heading at M), ``switch_deg``
        (where the arc-1 exit guard first holds), ``clear`` (no overlap along
        either arc) and ``margins`` (closed-form clearances [mm]).
    """
    sp = read_spec(table, config or GeometryConfig())
    fl = Floats(sp)
    q = fl.at(d, p)
    out = q.summary()
    out["R_min"] = sp.l / math.tan(sp.theta_max)
    out["p_min"] = sp.p_min
    if q.error is None and math.isfinite(q.gamma):
        ok, info = fl.clear(q)
        out["clear"] = ok
        out["margins"] = {k: v["margin"] for k, v in info.items() if isinstance(v, dict)}
    else:
        out["clear"] = False
        out["margins"] = {}
    return out


def geometry_results(table: Table, *, replay: bool = True,
                     timeout_s: float = DEFAULT_BACKSTOP,
                     rlimit: int = DEFAULT_GEOMETRY_RLIMIT,
                     config: GeometryConfig | None = None) -> list[Result]:
    """All geometry obligations of ``table`` (see the module docstring).

    Parameters
    ----------
    table : Table
        A loaded table with a ``maneuver`` section.
    replay : bool
        Also run every witness and a few points around the boundary in the
        closed-loop simulator (noise off); ``False`` is the fast path.
    timeout_s : float
        Wall-clock backstop per z3 query [s] (an answer cut by it is ``unknown``,
        flagged machine-dependent).
    rlimit : int
        Deterministic budget per z3 query, in z3 resource units (the budget that
        decides verdicts; 0 = unlimited). A certificate attempt before a direct
        clearance query gets a fixed share of it.
    config : GeometryConfig, optional
        Domain and layout.

    Returns
    -------
    list of Result
        Ids ``geometry.tangent``, ``geometry.switch``, ``geometry.steer-limit``,
        ``geometry.steer-limit.converse``, ``geometry.clear.<obstacle>.arc<k>``,
        ``geometry.clear.rear-car.at-F``, ``geometry.boundary``; a single
        ``geometry.maneuver`` unknown result when the table has no maneuver roles.
    """
    cfg = config or GeometryConfig()
    t0 = time.perf_counter()
    try:
        sp = read_spec(table, cfg)
    except (GeometryUnavailable, KeyError) as exc:
        loc = Location.of(table.loc)
        return [Result("geometry.maneuver", "geometry.maneuver", Verdict.UNKNOWN, loc,
                       f"geometry not checked: {exc}", severity="info",
                       seconds=time.perf_counter() - t0)]
    # one z3 context for the whole check, made for it: the verdicts do not depend on
    # what ran before in the process
    r = Run(sp, Budget(rlimit, timeout_s), replay, z3.Context())
    out: list[Result] = [tangent(r), switch(r), *steer_limit(r)]
    for arc in plane.ARCS:
        for obstacle in plane.OBSTACLES:
            out.append(clearance(r, arc, obstacle))
    out.append(at_f(r))
    out.append(boundary_result(r))
    return out
