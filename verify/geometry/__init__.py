"""The geometry of the S-shaped maneuver: Eq. 1 and Eq. 5 proved or refuted on the rule
table as written (docs/geometry.md).

It owns the obligations on the *ideal* S: two circular arcs tangent at ``M``, left at
the exact heading or odometer reading where an exit guard first holds (continuous time,
no controller step), with perfect sensing (ideal readings, no noise). Discrete-time and
noisy behaviour is the closed-loop search's (``verify.closedloop``); the simulator only
replays witnesses and boundary points here.

Modules: :mod:`.spec` (what is read from the table), :mod:`.floats` and
:mod:`.symbolic` (the same quantities in plain floats and in z3, through the solver's
translator with exact trigonometry), :mod:`.plane` (closed-form
clearances, exact swept overlap), :mod:`.run` (one check: witnesses and results),
:mod:`.arcs`, :mod:`.clearance`, :mod:`.at_f`, :mod:`.boundary` (the obligations),
:mod:`.replay` (the simulator run), :mod:`.obligations` (the entry points).

May import ``baliza.rules``, ``baliza.fsm``, ``baliza.sim``, ``baliza.verify.results``,
``baliza.verify.budget``, ``baliza.verify.solver`` and ``baliza.verify.closedloop``
(tests/test_layering.py).
"""

from baliza.verify.geometry.boundary import PAPER_MARGIN, Boundary, feasibility_boundary
from baliza.verify.geometry.obligations import geometry_results, maneuver_at
from baliza.verify.geometry.spec import GeometryConfig, GeometryUnavailable
from baliza.verify.geometry.symbolic import Budget

__all__ = [
    "PAPER_MARGIN",
    "Boundary",
    "Budget",
    "GeometryConfig",
    "GeometryUnavailable",
    "feasibility_boundary",
    "geometry_results",
    "maneuver_at",
]
