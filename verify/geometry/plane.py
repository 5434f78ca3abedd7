"""Plain-float plane geometry of the S-shaped maneuver: closed-form clearances and an exact sweep.

Frame of Eq. 5 of the seed paper (see ``docs/geometry.md``): the reference
(rear-axle centre) starts at ``I = (0, 0)`` with heading 0, ``x`` along the kerb,
``y`` to the left. Arc 1 turns about ``O_I = (0, -r1)``, arc 2 about
``O_F = (-q, -h + r2)`` with ``h = W + d`` and ``q`` the planned length of the S
(the gap ``p`` unless the table plans a shorter S); on both arcs the pose with heading
``a`` in ``[0, gamma]`` is the pose at the arc's heading-0 end (``I`` for arc 1,
``F = (-q, -h)`` for arc 2) rotated counter-clockwise by ``a`` about the centre.

Parked cars (same size as the moving car) occupy ``y in [-h - W/2, -h + W/2]``;
the front car ``x in [x_front, x_front + L]``, the rear car
``x in [x_front - p - L, x_front - p]``; the kerb is the half-plane
``y <= -h - W/2 - kerb_gap``. Under the reading of docs/conventions.md ``x_front = -b``.

Two independent float evaluations are provided:

* :func:`closed_form` -- the clearance conditions derived in ``docs/geometry.md``
  (each flagged ``exact`` or ``sufficient``);
* :func:`sweep` -- an exact overlap decision for a rectangle rotating about a
  point against a convex polygon: first contacts of convex polygons are
  vertex-on-edge events, which are solved in closed form (circle against
  segment); the overlap status is constant between consecutive events and is
  tested there with shapely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import shapely
from shapely import affinity

ARCS = (1, 2)
OBSTACLES = ("front-car", "rear-car", "kerb")

#: Intersection area [mm^2] above which two polygons overlap (below: touching).
AREA_TOL = 1e-6


@dataclass(frozen=True)
class Layout:
    """The moving car, the parked row and the kerb in the frame of Eq. 5 [mm].

    Attributes
    ----------
    W, L, b : float
        Width, length and rear overhang of the (moving and parked) cars [mm].
    d, p : float
        Lateral gap to the parked row and gap length [mm].
    kerb_gap : float
        Parked cars' right sides to the kerb edge [mm].
    x_front : float
        x of the front parked car's rear bumper [mm] (``-b`` under docs/conventions.md).
    """

    W: float
    L: float
    b: float
    d: float
    p: float
    kerb_gap: float
    x_front: float

    @property
    def h(self) -> float:
        return self.W + self.d

    @property
    def w(self) -> float:
        return self.W / 2

    def box(self, name: str) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` of an obstacle (the kerb as a large box) [mm]."""
        h, w = self.h, self.w
        if name == "front-car":
            return (self.x_front, -h - w, self.x_front + self.L, -h + w)
        if name == "rear-car":
            return (self.x_front - self.p - self.L, -h - w, self.x_front - self.p, -h + w)
        if name == "kerb":
            yk = -h - w - self.kerb_gap
            return (-1e5, yk - 1e4, 1e5, yk)
        raise KeyError(name)

    def polygon(self, name: str) -> shapely.Polygon:
        return shapely.box(*self.box(name))


@dataclass(frozen=True)
class Path:
    """The two arcs: radii [mm], the switch heading gamma [rad] and the planned length.

    ``length`` is the planned length of the S along the kerb [mm]: the S ends at
    ``F = (-length, -h)``; ``None`` means the gap ``p`` (the S of Eq. 5).
    """

    r1: float
    r2: float
    gamma: float
    length: float | None = None

    def q(self, lay: Layout) -> float:
        """The planned length [mm] (``F = (-q, -h)``)."""
        return lay.p if self.length is None else self.length

    def centre(self, arc: int, lay: Layout) -> tuple[float, float]:
        return (0.0, -self.r1) if arc == 1 else (-self.q(lay), -lay.h + self.r2)

    def pose(self, arc: int, a: float, lay: Layout) -> tuple[float, float, float]:
        """Reference point and heading at heading ``a`` on ``arc`` [mm, rad]."""
        if arc == 1:
            r = self.r1
            return (-r * math.sin(a), -r + r * math.cos(a), a)
        r = self.r2
        return (-self.q(lay) + r * math.sin(a), -lay.h + r - r * math.cos(a), a)


def body(x: float, y: float, phi: float, lay: Layout) -> shapely.Polygon:
    """The moving car's outline at reference ``(x, y)`` and heading ``phi``."""
    box = shapely.box(-lay.b, -lay.w, lay.L - lay.b, lay.w)
    return affinity.translate(affinity.rotate(box, phi, origin=(0, 0), use_radians=True), x, y)


def max_sc(a: float, c: float, g: float) -> tuple[float, float]:
    """Maximum of ``a sin(t) + c cos(t)`` over ``t in [0, g]`` and where it is attained."""
    cands = [(c, 0.0), (a * math.sin(g) + c * math.cos(g), g)]
    t = math.atan2(a, c)
    if 0.0 <= t <= g:
        cands.append((math.hypot(a, c), t))
    return max(cands)


@dataclass(frozen=True)
class Margin:
    """A closed-form clearance [mm]: > 0 clears; ``exact`` tells whether <= 0 means contact."""

    value: float
    exact: bool
    where_deg: float
    formula: str


def closed_form(lay: Layout, path: Path) -> dict[str, Margin]:
    """The clearance conditions of ``docs/geometry.md``, keyed ``"<obstacle>.arc<k>"``.

    Parameters
    ----------
    lay : Layout
    path : Path

    Returns
    -------
    dict of str to Margin
        ``value`` [mm] is positive when the swept body clears the obstacle; for
        ``exact`` margins a value <= 0 means contact or overlap, for the others
        (``sufficient``) it is inconclusive.
    """
    b, L, w, h, p, g = lay.b, lay.L, lay.w, lay.h, lay.p, path.gamma
    xf, r1, r2 = lay.x_front, path.r1, path.r2
    q = path.q(lay)  # F = (-q, -h)
    out: dict[str, Margin] = {}
    # arc 1, front car: its rear-left corner C vs the inner radius r1 - W/2 about O_I
    y_top = r1 - h + w
    vmax, t = max_sc(-xf, y_top, g)
    u = xf * math.cos(t) + y_top * math.sin(t)
    out["front-car.arc1"] = Margin(
        (r1 - w) - vmax, -b <= u <= L - b, math.degrees(t),
        "(r1 - W/2) - max_a(-x_front sin a + (r1 - h + W/2) cos a)",
    )
    # arc 1, rear car: the body's smallest x (rear-left corner) vs the rear car's front
    m, t = max_sc(r1 + w, b, g)
    out["rear-car.arc1"] = Margin(
        -m - (xf - p), False, math.degrees(t),
        "-max_a((r1 + W/2) sin a + b cos a) - (x_front - p)",
    )
    # arc 1, kerb: the lowest point (rear-right corner) vs the kerb line
    m, t = max_sc(b, -(r1 - w), g)
    yk = -h - w - lay.kerb_gap
    out["kerb.arc1"] = Margin(
        (-r1 - m) - yk, True, math.degrees(t),
        "-r1 - max_a(b sin a - (r1 - W/2) cos a) + h + W/2 + kerb_gap",
    )
    # arc 2, rear car: smallest x (rear-left corner) vs the rear car's front
    m, t = max_sc(-(r2 - w), b, g)
    out["rear-car.arc2"] = Margin(
        (-q - m) - (xf - p), t == 0.0, math.degrees(t),
        "-q - max_a(b cos a - (r2 - W/2) sin a) - (x_front - p), q the planned length",
    )
    # arc 2, kerb: lowest point (rear-right corner)
    m, t = max_sc(b, r2 + w, g)
    out["kerb.arc2"] = Margin(
        (-h + r2 - m) - yk, True, math.degrees(t),
        "r2 + W/2 + kerb_gap - max_a(b sin a + (r2 + W/2) cos a)",
    )
    # arc 2, front car: its nearest point to O_F vs the body's outer radius about O_F
    ox, oy = -q, -h + r2
    x0, y0, x1, y1 = lay.box("front-car")
    dx = max(x0 - ox, 0.0, ox - x1)
    dy = max(y0 - oy, 0.0, oy - y1)
    r_out = math.hypot(max(b, L - b), r2 + w)
    out["front-car.arc2"] = Margin(
        math.hypot(dx, dy) - r_out, False, float("nan"),
        "|O_F C| - sqrt(max(b, L-b)^2 + (r2 + W/2)^2), C the front car's point nearest O_F",
    )
    return out


@dataclass(frozen=True)
class Sweep:
    """Exact overlap decision of one arc against one obstacle.

    Attributes
    ----------
    overlap : bool
        The body's interior meets the obstacle's interior at some heading.
    first_deg : float or None
        Heading [deg] at which the first overlapping interval starts.
    area : float
        Largest overlap area found at the tested headings [mm^2].
    min_distance : float
        Smallest distance over 181 headings and the contact events [mm] (0 if overlapping).
    events_deg : tuple of float
        Headings [deg] of the vertex-on-edge contact events.
    """

    overlap: bool
    first_deg: float | None
    area: float
    min_distance: float
    events_deg: tuple[float, ...]


def _circle_segment(o: tuple[float, float], r: float, a: tuple[float, float],
                    bb: tuple[float, float]) -> list[tuple[float, float]]:
    ex, ey = bb[0] - a[0], bb[1] - a[1]
    fx, fy = a[0] - o[0], a[1] - o[1]
    qa = ex * ex + ey * ey
    qb = 2 * (fx * ex + fy * ey)
    qc = fx * fx + fy * fy - r * r
    disc = qb * qb - 4 * qa * qc
    if qa == 0 or disc < 0:
        return []
    sq = math.sqrt(disc)
    pts = []
    for t in ((-qb - sq) / (2 * qa), (-qb + sq) / (2 * qa)):
        if -1e-12 <= t <= 1 + 1e-12:
            pts.append((a[0] + t * ex, a[1] + t * ey))
    return pts


def _edges(poly: shapely.Polygon) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    c = list(poly.exterior.coords)
    return [((c[i][0], c[i][1]), (c[i + 1][0], c[i + 1][1])) for i in range(len(c) - 1)]


def sweep(lay: Layout, path: Path, arc: int, obstacle: str, samples: int = 181) -> Sweep:
    """Decide exactly whether the body swept along ``arc`` overlaps ``obstacle``.

    Parameters
    ----------
    lay : Layout
    path : Path
    arc : {1, 2}
    obstacle : {"front-car", "rear-car", "kerb"}
    samples : int
        Headings at which the distance is sampled (the overlap decision does not
        depend on it).

    Returns
    -------
    Sweep
    """
    if not (math.isfinite(path.r1) and math.isfinite(path.r2) and math.isfinite(path.gamma)):
        # a NaN pose makes shapely fail ("Points of LinearRing do not form a closed linestring")
        raise ValueError(f"sweep: the arcs are not defined (r1 = {path.r1}, r2 = {path.r2}, "
                         f"gamma = {path.gamma})")
    g = path.gamma
    o = path.centre(arc, lay)
    b0 = body(*path.pose(arc, 0.0, lay), lay)
    obs = lay.polygon(obstacle)
    two_pi = 2 * math.pi
    events: set[float] = set()
    for v in list(b0.exterior.coords)[:-1]:  # body vertices against obstacle edges
        r = math.hypot(v[0] - o[0], v[1] - o[1])
        th = math.atan2(v[1] - o[1], v[0] - o[0])
        for a, bb in _edges(obs):
            for q in _circle_segment(o, r, a, bb):
                dlt = (math.atan2(q[1] - o[1], q[0] - o[0]) - th) % two_pi
                if dlt <= g:
                    events.add(dlt)
    for q0 in list(obs.exterior.coords)[:-1]:  # obstacle vertices against body edges
        r = math.hypot(q0[0] - o[0], q0[1] - o[1])
        th = math.atan2(q0[1] - o[1], q0[0] - o[0])
        for a, bb in _edges(b0):
            for q in _circle_segment(o, r, a, bb):
                dlt = (th - math.atan2(q[1] - o[1], q[0] - o[0])) % two_pi
                if dlt <= g:
                    events.add(dlt)
    ev = sorted({0.0, g, *events})
    tests = [*ev, *((x + y) / 2 for x, y in zip(ev, ev[1:], strict=False))]
    worst, first = 0.0, None
    for ang in sorted(tests):
        area = body(*path.pose(arc, ang, lay), lay).intersection(obs).area
        if area > AREA_TOL:
            if first is None:
                # the overlap started at the last event at or before ang
                first = max(x for x in ev if x <= ang)
            worst = max(worst, area)
    mind = math.inf
    if first is None:
        for ang in [*(g * i / (samples - 1) for i in range(samples)), *ev]:
            mind = min(mind, body(*path.pose(arc, ang, lay), lay).distance(obs))
    else:
        mind = 0.0
    return Sweep(first is not None, None if first is None else math.degrees(first), worst, mind,
                 tuple(math.degrees(e) for e in sorted(events)))
