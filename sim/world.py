"""The static world: kerb, parked vehicles and obstacles, start pose, end of road.

The paper's layout (:meth:`World.paper`), in the conventions of ``docs/conventions.md``:
x along the kerb in the direction of the search drive, y to the left, the
parked row and the kerb on the right (-y)::

      y=0  ---- moving car, centreline y = 0, heading 0, driving +x ---->
           [ rear_car ]   <----- p ----->   [ front_car ]
      x:  -p-L       -p                   0             L
           parked cars' centre y = -(W + d), left sides at -W/2 - d
      ====================== kerb at -(3W/2 + d) - kerb_gap =========

``rear_car`` is the parked car behind the gap (its front bumper at ``x = -p``),
``front_car`` the one ahead of it (its rear bumper at ``x = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import shapely
from shapely import affinity

from baliza.sim.raycast import Segments, polygon_segments
from baliza.sim.vehicle import Pose, VehicleParams

ObstacleKind = Literal["vehicle", "obstacle", "kerb"]

REAR_CAR = "rear_car"
FRONT_CAR = "front_car"
KERB = "kerb"


@dataclass(frozen=True)
class Obstacle:
    """A named static obstacle.

    Attributes
    ----------
    name : str
        Unique name (used in collision outcomes and clearances).
    polygon : shapely.Polygon
        Outline in the world frame [mm].
    kind : {"vehicle", "obstacle", "kerb"}
        What it is (for plotting and reports).
    """

    name: str
    polygon: shapely.Polygon
    kind: ObstacleKind = "obstacle"


@dataclass(frozen=True)
class PaperLayout:
    """Parameters of a paper-style layout, kept for the final-pose metrics.

    Attributes
    ----------
    d : float
        Lateral gap between the moving car's right side (at y = 0 centreline)
        and the parked cars' left sides [mm].
    p : float
        Length of the gap between the parked cars, bumper to bumper [mm].
    row_y : float
        Centre y of the parked row, ``-(W + d)`` [mm].
    rear_name, front_name : str
        Names of the parked cars behind and ahead of the gap.
    kerb_y : float or None
        y of the kerb edge [mm].
    """

    d: float
    p: float
    row_y: float
    rear_name: str = REAR_CAR
    front_name: str = FRONT_CAR
    kerb_y: float | None = None


def vehicle_polygon(
    cx: float, cy: float, heading: float, length: float, width: float
) -> shapely.Polygon:
    """Rectangle of a parked vehicle from its centre [mm], heading [rad] and size [mm]."""
    box = shapely.box(-length / 2, -width / 2, length / 2, width / 2)
    box = affinity.rotate(box, heading, origin=(0, 0), use_radians=True)
    return affinity.translate(box, cx, cy)


@dataclass(frozen=True)
class World:
    """A static scene for the simulator.

    Attributes
    ----------
    obstacles : tuple of Obstacle
        Everything the vehicle can hit and the lasers can see (kerb included).
    start : Pose
        Start pose of the moving vehicle.
    x_end : float
        End of the road [mm]: when the rear-axle reference passes ``x > x_end``
        without the controller finishing, the run is ``refused``.
    vehicle : VehicleParams
        The moving vehicle the world was built for (default of :func:`sim.loop.run`).
    layout : PaperLayout or None
        Set for paper layouts; enables gap and centring metrics.
    """

    obstacles: tuple[Obstacle, ...]
    start: Pose
    x_end: float = math.inf
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    layout: PaperLayout | None = None

    def __post_init__(self) -> None:
        names = [o.name for o in self.obstacles]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate obstacle names: {sorted(dup)}")
        for o in self.obstacles:
            if o.polygon.is_empty or not o.polygon.is_valid:
                raise ValueError(f"obstacle {o.name!r} has an empty or invalid polygon")

    # ------------------------------------------------------------------ access
    @property
    def names(self) -> tuple[str, ...]:
        """Obstacle names in order."""
        return tuple(o.name for o in self.obstacles)

    def obstacle(self, name: str) -> Obstacle:
        """The obstacle called ``name`` (KeyError if absent)."""
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(name)

    @cached_property
    def polygons(self) -> np.ndarray:
        """Obstacle polygons as a numpy object array (for vectorised shapely calls)."""
        arr = np.empty(len(self.obstacles), dtype=object)
        for i, o in enumerate(self.obstacles):
            arr[i] = o.polygon
        shapely.prepare(arr)
        return arr

    @cached_property
    def segments(self) -> Segments:
        """All obstacle edges, for ray casting."""
        return polygon_segments([o.polygon for o in self.obstacles])

    # ------------------------------------------------------------------ edits
    def with_start(self, start: Pose) -> World:
        """Copy with another start pose."""
        return World(self.obstacles, start, self.x_end, self.vehicle, self.layout)

    def without(self, *names: str) -> World:
        """Copy without the named obstacles (KeyError for an unknown name)."""
        for n in names:
            self.obstacle(n)
        kept = tuple(o for o in self.obstacles if o.name not in names)
        layout = self.layout
        if layout is not None and (layout.front_name in names or layout.rear_name in names):
            layout = None
        return World(kept, self.start, self.x_end, self.vehicle, layout)

    def with_obstacles(self, *extra: Obstacle) -> World:
        """Copy with extra obstacles added."""
        return World(self.obstacles + extra, self.start, self.x_end, self.vehicle, self.layout)

    # ------------------------------------------------------------------ paper
    @classmethod
    def paper(
        cls,
        d: float,
        p: float,
        *,
        vehicle: VehicleParams | None = None,
        kerb_gap: float = 50.0,
        kerb_depth: float = 150.0,
        start_offset: float | None = None,
        x_end: float | None = None,
        rear_misalign: tuple[float, float] = (0.0, 0.0),
        front_misalign: tuple[float, float] = (0.0, 0.0),
        kerb: bool = True,
    ) -> World:
        """The paper's layout: two parked cars around a gap, a kerb, a start pose.

        Parameters
        ----------
        d : float
            Lateral distance [mm] from the moving car's right side to the
            parked cars' left sides; parked centres at ``y = -(W + d)``.
            ``d <= 0`` is allowed (> -W): the start then overlaps the row
            laterally, and a start alongside a parked car is a collision at 0.
        p : float
            Gap length [mm], rear car's front bumper at ``x = -p``, front
            car's rear bumper at ``x = 0``.
        vehicle : VehicleParams, optional
            Moving vehicle; the parked cars have the same W and L.
        kerb_gap : float
            Distance [mm] from the parked cars' right sides to the kerb edge.
        kerb_depth : float
            Width [mm] of the kerb strip polygon (beyond its edge).
        start_offset : float, optional
            How far [mm] the moving car's front bumper starts ahead of the rear
            car's rear bumper (default ``L / 2``: SF1 alongside the rear car,
            so the search drive passes the rear car, the gap and the front car).
        x_end : float, optional
            End of road for the rear-axle reference [mm]; default ``2 L``
            (one car length past the front car's front bumper).
        rear_misalign, front_misalign : (float, float)
            ``(lateral [mm], heading [rad])`` offsets of each parked car
            about its centre; positive lateral moves it towards the road (+y).
        kerb : bool
            Whether to include the kerb.

        Returns
        -------
        World
        """
        v = vehicle if vehicle is not None else VehicleParams()
        if not (math.isfinite(d) and d > -v.W):
            raise ValueError(f"d must be finite and > -W, got {d!r}")
        if not (math.isfinite(p) and p > 0):
            raise ValueError(f"p must be finite and > 0, got {p!r}")
        W, L = v.W, v.L
        row_y = -(W + d)
        rear = vehicle_polygon(
            -p - L / 2, row_y + rear_misalign[0], rear_misalign[1], L, W
        )
        front = vehicle_polygon(L / 2, row_y + front_misalign[0], front_misalign[1], L, W)
        off = L / 2 if start_offset is None else start_offset
        start_x = (-p - L + off) - (L - v.b)
        end = 2 * L if x_end is None else x_end
        obstacles = [
            Obstacle(REAR_CAR, rear, "vehicle"),
            Obstacle(FRONT_CAR, front, "vehicle"),
        ]
        kerb_y: float | None = None
        if kerb:
            kerb_y = row_y - W / 2 - kerb_gap
            x_lo = min(start_x - v.L, -p - L) - 2000.0
            x_hi = max(end, L) + 2000.0
            obstacles.append(
                Obstacle(KERB, shapely.box(x_lo, kerb_y - kerb_depth, x_hi, kerb_y), "kerb")
            )
        layout = PaperLayout(d=d, p=p, row_y=row_y, kerb_y=kerb_y)
        return cls(tuple(obstacles), Pose(start_x, 0.0, 0.0), end, v, layout)
