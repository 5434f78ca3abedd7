"""The properties ``baliza search`` attacks, read from the rule table.

Each closed-loop run (:class:`sim.Outcome`) is judged against five properties;
a violated one is reported by its name:

``no-collision``
    The vehicle never touches a parked car or the kerb.
``no-controller-error``
    The table can always be evaluated (no division by zero, no ``asin`` out of
    its domain, no output reading a missing input).
``no-timeout``
    The run ends (parked, refused or collided) before ``t_max``.
``acceptance``
    A maneuver the controller *accepts* -- it fires the table's
    ``maneuver.start`` transition (``S3.go``) or reaches a final state -- ends
    parked and meeting every criterion of the table's ``acceptance`` section.
``refusal-sound``
    A gap the controller *refuses* (it drives past the end of the road without
    accepting a maneuver) is really too small by the geometry, within a margin:
    ``p_eff < p_needed(d_eff) + margin``.

The geometry of ``refusal-sound``: the S-shaped path of Eq. 5 at the table's
own ``R_min`` from the lateral distance ``h = W + d`` has length
``p_S(d) = sqrt(4 R_min h - h**2)`` (``2 R_min`` when ``h >= 2 R_min``); no
two-arc S with radii ``>= R_min`` from the start point I of the paper fits a
shorter gap. This is the ``p*(d)`` that
:func:`verify.geometry.feasibility_boundary` computes for the faithful ``paper``
table (binding: the start guard); that function is not called here because its
``p*`` is defined by the table's own start guard (circular for judging the
guard's refusals) and it costs seconds per call. The margin defaults to the table's safety
distance ``s`` (``0.1 L`` if the table has none) plus 30 mm of sensing
tolerance (the gap is measured by odometry between two 10 Hz laser scans at
``v_search``: up to one scan interval at each end). ``d_eff`` and ``p_eff`` are
lenient towards the controller: ``d_eff`` adds the start lateral offset and the
lateral drift of a start heading up to I, and the parked cars' lateral
misalignment; ``p_eff`` subtracts how far rotated parked cars reach into the gap.

Robustness: :attr:`Judgement.robustness` is a signed, dimensionless margin per
property (negative iff violated, -1 for an outright failure) that the guided
search minimises and hypothesis' ``target()`` maximises the negation of.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from baliza.rules.evaluate import compile_scalar
from baliza.rules.expr import Compare
from baliza.rules.model import METRICS, Table
from baliza.sim import Outcome
from baliza.verify.closedloop.world import Scenario

#: Property names, in classification priority (a run violating several is
#: classified by the first).
PROPERTIES: tuple[str, ...] = ("no-collision", "no-controller-error", "no-timeout",
                               "acceptance", "refusal-sound")

#: Sensing tolerance added to the refusal margin [mm].
SENSING_TOLERANCE_MM = 30.0

#: Clearance scale of the collision robustness [mm].
CLEARANCE_SCALE_MM = 50.0


@dataclass(frozen=True)
class Violation:
    """One violated property of one run."""

    property: str
    message: str


@dataclass(frozen=True)
class Judgement:
    """A run judged against the properties.

    Attributes
    ----------
    accepted : bool
        The controller accepted a maneuver.
    violations : tuple of Violation
        In :data:`PROPERTIES` order.
    robustness : dict of str to float
        Signed margin per applicable property (negative iff violated).
    clearance : float
        Smallest clearance to any obstacle over the run [mm].
    """

    accepted: bool
    violations: tuple[Violation, ...]
    robustness: Mapping[str, float]
    clearance: float

    def violated(self, properties: Iterable[str]) -> Violation | None:
        """The first violation among ``properties`` (priority order), if any."""
        wanted = set(properties)
        for v in self.violations:
            if v.property in wanted:
                return v
        return None

    def score(self, properties: Iterable[str]) -> float:
        """Smallest robustness over ``properties`` (``+inf`` if none applies)."""
        vals = [r for k, r in self.robustness.items() if k in set(properties)]
        return min(vals, default=math.inf)


class PropertyJudge:
    """Judges runs of one table: its acceptance criteria, its maneuver, its geometry.

    Parameters
    ----------
    table : Table
    refusal_margin : float, optional
        Margin of ``refusal-sound`` [mm]; default ``s + 30`` (see the module docstring).
    """

    def __init__(self, table: Table, refusal_margin: float | None = None) -> None:
        self.table = table
        c = table.constants
        self.constants = dict(c)
        self.W, self.L = c["W"], c["L"]
        self.b = c["b"]
        self.R_min = c["R_min"] if "R_min" in c else c["l"] / math.tan(c["theta_max"])
        safety = c["s"] if "s" in c else 0.1 * self.L
        self.refusal_margin = (safety + SENSING_TOLERANCE_MM if refusal_margin is None
                               else float(refusal_margin))
        self.start_state: str | None = None
        if table.maneuver is not None:
            for tr in table.transitions:
                if tr.id == table.maneuver.start:
                    self.start_state = tr.target
        self.final_states = {s.name for s in table.states if s.final}
        self._criteria = [(cr.id, cr.expr, compile_scalar(cr.expr)) for cr in table.acceptance]
        self._sides = {cid: (compile_scalar(e.left), compile_scalar(e.right), e.op)
                       for cid, e, _ in self._criteria if isinstance(e, Compare)}

    # -- geometry ----------------------------------------------------------------

    def needed_gap(self, d: float) -> float:
        """Shortest gap [mm] the S of Eq. 5 at ``R_min`` fits from lateral distance ``d``."""
        h = self.W + d
        if h >= 2 * self.R_min:
            return 2 * self.R_min
        return math.sqrt(4 * self.R_min * h - h * h)

    def effective_layout(self, sc: Scenario) -> tuple[float, float]:
        """``(d_eff, p_eff)`` of a scenario, lenient towards a refusal [mm]."""
        w = dict(sc.world)
        lateral = float(w.get("start_lateral", 0.0))
        heading = float(w.get("start_heading", 0.0))
        off = float(w.get("start_offset", self.L / 2))
        start_x = (-sc.p - self.L + off) - (self.L - self.b)
        travel = max(0.0, self.b - start_x)  # to I: rear bumper level with x = 0
        lat_at_i = lateral + travel * math.tan(heading)
        rear = w.get("rear_misalign", (0.0, 0.0))
        front = w.get("front_misalign", (0.0, 0.0))
        d_eff = sc.d + max(lateral, lat_at_i, 0.0) + max(abs(rear[0]), abs(front[0]))
        reach = 0.0
        for _, dphi in (rear, front):
            a = abs(float(dphi))
            reach += (self.L / 2) * (math.cos(a) - 1) + (self.W / 2) * math.sin(a)
        return d_eff, sc.p - max(reach, 0.0)

    # -- judging -----------------------------------------------------------------

    def accepted(self, outcome: Outcome) -> bool:
        """Did the controller accept a maneuver (maneuver start or a final state)?"""
        states = set(outcome.states)
        if self.start_state is not None and self.start_state in states:
            return True
        if states & self.final_states:
            return True
        return self.start_state is None and outcome.kind == "parked"

    def criterion_values(self, outcome: Outcome) -> dict[str, tuple[float, str, float]]:
        """``(measured, op, threshold)`` of every comparison criterion of the run: the
        two sides of its ``require`` evaluated on the final-pose metrics (NaN where a
        side cannot be evaluated), in the table's units (mm, rad).

        Examples
        --------
        >>> from baliza.rules import load
        >>> from baliza.verify.closedloop.world import Scenario, simulate
        >>> t = load("paper")
        >>> vals = PropertyJudge(t).criterion_values(simulate(t, Scenario(65, 900)))
        >>> measured, op, threshold = vals["aligned"]
        >>> op, round(threshold, 6)
        ('<=', 0.034907)
        """
        env = self._metric_env(outcome)
        out: dict[str, tuple[float, str, float]] = {}
        for cid, (left_fn, right_fn, op) in self._sides.items():
            try:
                out[cid] = (float(left_fn(env)), op, float(right_fn(env)))
            except (ArithmeticError, ValueError):
                out[cid] = (math.nan, op, math.nan)
        return out

    def _metric_env(self, outcome: Outcome) -> dict[str, Any]:
        env: dict[str, Any] = dict(self.constants)
        for name in METRICS:
            env[name] = float(getattr(outcome.metrics, name))
        return env

    def criterion_margins(self, outcome: Outcome) -> dict[str, float]:
        """Relative margin per acceptance criterion (negative iff it fails)."""
        env = self._metric_env(outcome)
        out: dict[str, float] = {}
        for cid, _, _fn in self._criteria:
            passed = outcome.acceptance.criteria.get(cid, False)
            if cid in self._sides:
                left_fn, right_fn, op = self._sides[cid]
                try:
                    left, right = float(left_fn(env)), float(right_fn(env))
                except (ArithmeticError, ValueError):
                    left = right = math.nan
                if math.isfinite(left) and math.isfinite(right):
                    diff = right - left if op in ("<", "<=") else left - right
                    if op in (">", ">=", "<", "<="):
                        scale = max(abs(right), abs(left), 1e-9)
                        margin = diff / scale
                        # keep the sign consistent with the verdict of the run
                        if passed and margin < 0 or (not passed and margin >= 0):
                            margin = 1e-9 if passed else -1e-9
                        out[cid] = margin
                        continue
            out[cid] = 1.0 if passed else -1.0
        return out

    def judge(self, sc: Scenario, outcome: Outcome) -> Judgement:
        """Judge one run of scenario ``sc``.

        Raises
        ------
        ValueError
            For a run ``stopped`` by a wall-clock deadline (:func:`sim.loop.run`):
            it did not end, so it violates nothing and satisfies nothing.
        """
        if outcome.kind == "stopped":
            raise ValueError("a run stopped by the wall-clock deadline cannot be judged")
        viol: list[Violation] = []
        rob: dict[str, float] = {}
        clearance = float(outcome.metrics.min_clearance_overall)
        accepted = self.accepted(outcome)
        if outcome.kind == "collision":
            c = outcome.collision
            where = (f" with {c.obstacle} at t = {c.t:.2f} s in state {c.state} "
                     f"(after {c.last_transition})") if c is not None else ""
            viol.append(Violation("no-collision", f"collision{where}"))
            rob["no-collision"] = -1.0
        else:
            rob["no-collision"] = clearance / CLEARANCE_SCALE_MM
        if outcome.kind == "controller_error":
            viol.append(Violation("no-controller-error", f"controller error: {outcome.error}"))
            rob["no-controller-error"] = -1.0
        else:
            rob["no-controller-error"] = 1.0
        if outcome.kind == "timeout":
            viol.append(Violation("no-timeout", f"no end within t_max = {sc.t_max:g} s "
                                  f"(state {outcome.state})"))
            rob["no-timeout"] = -1.0
        else:
            rob["no-timeout"] = 1.0
        if accepted:
            if outcome.kind == "parked":
                margins = self.criterion_margins(outcome)
                failing = [k for k, ok in outcome.acceptance.criteria.items() if not ok]
                rob["acceptance"] = min(margins.values(), default=1.0)
                if failing:
                    viol.append(Violation(
                        "acceptance", "accepted maneuver parked without meeting "
                        + ", ".join(f"{k}" for k in failing)))
            else:
                rob["acceptance"] = -1.0
                viol.append(Violation("acceptance", f"accepted maneuver ended {outcome.kind} "
                                      f"in state {outcome.state}"))
        if outcome.kind == "refused" and not accepted:
            d_eff, p_eff = self.effective_layout(sc)
            need = self.needed_gap(d_eff)
            slack = need + self.refusal_margin - p_eff
            rob["refusal-sound"] = slack / 100.0
            if slack <= 0:
                viol.append(Violation(
                    "refusal-sound",
                    f"refused a gap of {p_eff:.1f} mm at d = {d_eff:.1f} mm although "
                    f"{need:.1f} mm suffice (margin {self.refusal_margin:.1f} mm)"))
        order = {p: i for i, p in enumerate(PROPERTIES)}
        viol.sort(key=lambda v: order[v.property])
        return Judgement(accepted, tuple(viol), rob, clearance)


__all__ = ["PROPERTIES", "Judgement", "PropertyJudge", "Violation"]
