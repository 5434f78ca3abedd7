"""Final-pose metrics of a run and ready-made acceptance criteria."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import shapely

from baliza.sim.vehicle import Pose, VehicleParams, wrap_angle
from baliza.sim.world import World


@dataclass(frozen=True)
class FinalMetrics:
    """How well the vehicle ended up parked.

    Attributes
    ----------
    outcome : str
        Outcome kind of the run (``parked``, ``collision``, ...).
    pose : Pose
        Final pose of the rear-axle reference.
    heading_error : float
        Final heading relative to the parked row (heading 0), wrapped to
        (-pi, pi] [rad].
    lateral_offset : float
        Body-centre y minus the parked row's nominal centre y ``-(W + d)``
        [mm]; positive means towards the road. NaN without a paper layout.
    gap_front : float
        Longitudinal (x) gap from the vehicle's foremost point to the front
        parked car's rearmost point [mm]; negative when they overlap in x.
        NaN without a paper layout.
    gap_rear : float
        Longitudinal gap from the rear parked car's foremost point to the
        vehicle's rearmost point [mm]. NaN without a paper layout.
    centring_error : float
        ``(gap_front - gap_rear) / 2`` [mm]: how far the vehicle is behind
        (positive) or ahead (negative) of the centre of the gap.
    time_s : float
        Simulated time at the end of the run [s].
    maneuver_time_s : float
        Time from the first state change to the end [s] (NaN if the
        controller never left its initial state).
    min_clearance : Mapping[str, float]
        Smallest footprint-to-obstacle distance over the run, per obstacle [mm].
    """

    outcome: str
    pose: Pose
    heading_error: float
    lateral_offset: float
    gap_front: float
    gap_rear: float
    centring_error: float
    time_s: float
    maneuver_time_s: float
    min_clearance: Mapping[str, float] = field(default_factory=dict)

    @property
    def min_clearance_overall(self) -> float:
        """Smallest clearance to any obstacle [mm] (inf without obstacles)."""
        return min(self.min_clearance.values(), default=math.inf)


def final_metrics(
    outcome: str,
    pose: Pose,
    world: World,
    vehicle: VehicleParams,
    *,
    time_s: float,
    maneuver_time_s: float = math.nan,
    min_clearance: Mapping[str, float] | None = None,
) -> FinalMetrics:
    """Compute :class:`FinalMetrics` for a final pose.

    Parameters
    ----------
    outcome : str
        Outcome kind.
    pose : Pose
        Final pose.
    world : World
        Gives the parked row (``world.layout``) and the parked cars.
    vehicle : VehicleParams
    time_s, maneuver_time_s : float
        Times [s].
    min_clearance : Mapping[str, float], optional
        Per-obstacle minimum clearances [mm].
    """
    heading = wrap_angle(pose.phi)
    lateral = gap_front = gap_rear = centring = math.nan
    layout = world.layout
    if layout is not None:
        _, cy = vehicle.body_centre(pose)
        lateral = cy - layout.row_y
        xmin, _, xmax, _ = shapely.bounds(vehicle.footprint(pose))
        try:
            front = world.obstacle(layout.front_name).polygon
            gap_front = float(shapely.bounds(front)[0] - xmax)
        except KeyError:
            pass
        try:
            rear = world.obstacle(layout.rear_name).polygon
            gap_rear = float(xmin - shapely.bounds(rear)[2])
        except KeyError:
            pass
        centring = (gap_front - gap_rear) / 2
    return FinalMetrics(
        outcome=outcome,
        pose=pose,
        heading_error=heading,
        lateral_offset=float(lateral),
        gap_front=float(gap_front),
        gap_rear=float(gap_rear),
        centring_error=float(centring),
        time_s=time_s,
        maneuver_time_s=maneuver_time_s,
        min_clearance=dict(min_clearance or {}),
    )


def paper_acceptance(
    *,
    heading_deg: float = 5.0,
    lateral_mm: float = 30.0,
    centring_mm: float = 50.0,
    min_gap_mm: float = 0.0,
) -> Callable[[FinalMetrics], dict[str, bool]]:
    """Acceptance criteria for a "perfect parallel parking" (our tolerances).

    Parameters
    ----------
    heading_deg : float
        Largest accepted ``|heading_error|`` [deg].
    lateral_mm : float
        Largest accepted ``|lateral_offset|`` [mm].
    centring_mm : float
        Largest accepted ``|centring_error|`` [mm].
    min_gap_mm : float
        Smallest accepted front and rear gap [mm].

    Returns
    -------
    callable
        ``FinalMetrics -> {criterion: passed}``; NaN metrics fail.
    """

    def check(m: FinalMetrics) -> dict[str, bool]:
        return {
            "heading": abs(m.heading_error) <= math.radians(heading_deg),
            "lateral": abs(m.lateral_offset) <= lateral_mm,
            "centring": abs(m.centring_error) <= centring_mm,
            "gap_front": m.gap_front >= min_gap_mm,
            "gap_rear": m.gap_rear >= min_gap_mm,
        }

    return check
