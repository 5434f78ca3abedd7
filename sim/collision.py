"""Collision and clearance: vehicle footprint against every obstacle, without tunnelling.

Swept-region guarantee
----------------------
Between two simulator steps the vehicle moves rigidly along a circular arc
(or a straight line) of the rear-axle reference. Every body point ``q`` moves
on an arc of the same turning angle ``dphi`` from ``q0 in F0`` to ``q1 in
F1`` (the footprints at the two poses). Hence

* the chord ``[q0, q1]`` lies in ``hull(F0 u F1)`` (the convex hull of both
  footprints), and
* the arc deviates from its chord by at most its sagitta
  ``c / 2 * tan(|dphi| / 4)``, where ``c`` is the chord length; the farthest
  body point from the turning centre is a corner, so the largest corner
  chord ``c_max`` bounds every chord.

So the region swept during the step is contained in ``hull(F0 u F1)``
enlarged by ``c_max / 2 * tan(|dphi| / 4)``; we enlarge by the Minkowski
sum with a square of that half-side (the hull of the corners of small squares
around the eight body corners), which contains the round enlargement. An
obstacle that does not meet this polygon was not touched during the step,
whatever its thickness: no tunnelling. Steps turning more than ``max_turn``
are split into sub-steps.

The hull is conservative: every point of it lies within ``c_max`` of ``F0``
(a convex combination of ``q0`` and ``q1``), so it over-reports by at most
``c_max + sagitta`` (~1-2 mm per step at the paper's speeds). The exact
check, :meth:`CollisionChecker.check_step`, therefore re-checks a coarse hit
on sub-steps in which no body point travels more than ``tol`` (0.05 mm) and
bisects the first hitting sub-step for the contact time: no contact is ever
missed, and a reported one means the body came within about ``tol`` of the
obstacle (the tests pin both directions).

Touching counts as a collision (shapely ``intersects``): a clearance of
exactly 0 is a contact.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from baliza.sim.vehicle import Pose, VehicleParams, footprint_corners_np
from baliza.sim.world import World

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Contact:
    """First contact between the vehicle and an obstacle.

    Attributes
    ----------
    obstacle : str
        Name of the obstacle hit.
    point : tuple of float
        A point of the contact region [mm].
    t : float
        Time of first contact [s] (bisected inside the step).
    pose : Pose
        Vehicle pose at the contact time.
    """

    obstacle: str
    point: tuple[float, float]
    t: float
    pose: Pose


def swept_polygon(
    pose0: Pose, pose1: Pose, vehicle: VehicleParams, max_turn: float = math.radians(20.0)
) -> shapely.Geometry:
    """Polygon containing every point the body covers moving from ``pose0`` to ``pose1``.

    Parameters
    ----------
    pose0, pose1 : Pose
        Consecutive poses joined by a constant-curvature motion.
    vehicle : VehicleParams
    max_turn : float
        Largest heading change [rad] handled in one piece; larger turns are
        split (by linear interpolation of the pose, valid for arcs).

    Returns
    -------
    shapely geometry
        See the module docstring for the containment argument.
    """
    dphi = pose1.phi - pose0.phi
    n = max(1, math.ceil(abs(dphi) / max_turn))
    if n > 1:
        # intermediate poses on the arc: the rear axle moves on the circle,
        # reconstruct from the chord geometry (exact for arcs)
        pieces = []
        poses = _arc_poses(pose0, pose1, n)
        for a, b in zip(poses[:-1], poses[1:], strict=True):
            pieces.append(swept_polygon(a, b, vehicle, max_turn))
        return shapely.union_all(pieces)
    c0 = vehicle.corners(pose0)
    c1 = vehicle.corners(pose1)
    pts = np.vstack([c0, c1])
    if dphi != 0.0:
        c_max = float(np.max(np.hypot(*(c1 - c0).T)))
        pts = _inflate(pts, c_max / 2 * math.tan(abs(dphi) / 4))
    return shapely.convex_hull(shapely.multipoints(pts))


_SQUARE = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


def _inflate(pts: FloatArray, r: ArrayLike) -> FloatArray:
    """Points ``pts (..., n, 2)`` replaced by the corners of squares of half-side ``r``.

    ``hull(pts + square) = hull(pts) + square``, which contains the disc
    enlargement by ``r``: a sound, buffer-free dilation of a convex hull.
    """
    ra = np.asarray(r, dtype=float)[..., None, None, None]
    out = pts[..., :, None, :] + ra * _SQUARE  # (..., n, 4, 2)
    return np.asarray(out.reshape(*pts.shape[:-2], -1, 2))


def _arc_poses(pose0: Pose, pose1: Pose, n: int) -> list[Pose]:
    """``n + 1`` poses along the constant-curvature motion from ``pose0`` to ``pose1``."""
    dphi = pose1.phi - pose0.phi
    dx, dy = pose1.x - pose0.x, pose1.y - pose0.y
    chord = math.hypot(dx, dy)
    mid = pose0.phi + dphi / 2
    # signed arc length: chord = ds * sinc(dphi/2); sign from the direction vs heading
    sign = 1.0 if (dx * math.cos(mid) + dy * math.sin(mid)) >= 0 else -1.0
    sinc = 1.0 if abs(dphi) < 1e-9 else math.sin(dphi / 2) / (dphi / 2)
    ds = sign * chord / sinc
    out = []
    for k in range(n + 1):
        f = k / n
        dph = dphi * f
        s = ds * f
        sc = 1.0 if abs(dph) < 1e-9 else math.sin(dph / 2) / (dph / 2)
        m = pose0.phi + dph / 2
        out.append(Pose(pose0.x + s * sc * math.cos(m), pose0.y + s * sc * math.sin(m),
                        pose0.phi + dph))
    return out


class CollisionChecker:
    """Checks steps against the obstacles of a world and keeps minimum clearances.

    Parameters
    ----------
    world : World
    vehicle : VehicleParams

    Attributes
    ----------
    min_clearance : ndarray
        Smallest distance [mm] seen so far between the footprint and each
        obstacle (order of ``world.obstacles``).
    """

    def __init__(self, world: World, vehicle: VehicleParams) -> None:
        self.world = world
        self.vehicle = vehicle
        self.names = world.names
        self.polygons = world.polygons
        self.min_clearance = np.full(len(self.names), np.inf)
        self._cache: dict[Pose, FloatArray] = {}

    def _corners(self, pose: Pose) -> FloatArray:
        c = self._cache.get(pose)
        if c is None:
            if len(self._cache) > 8:
                self._cache.clear()
            c = self._cache[pose] = self.vehicle.corners(pose)
        return c

    def clearance(self, pose: Pose) -> FloatArray:
        """Distance [mm] from the footprint at ``pose`` to each obstacle (0 when touching)."""
        if len(self.names) == 0:
            return np.zeros(0)
        fp = shapely.Polygon(self._corners(pose))
        return np.asarray(shapely.distance(fp, self.polygons), dtype=float)

    def observe(self, pose: Pose) -> FloatArray:
        """Record the clearances at ``pose`` into :attr:`min_clearance` and return them."""
        d = self.clearance(pose)
        np.minimum(self.min_clearance, d, out=self.min_clearance)
        return d

    def hits(self, pose0: Pose, pose1: Pose, clear0: FloatArray | None = None) -> list[int]:
        """Indices of obstacles the coarse swept hull meets from ``pose0`` to ``pose1``.

        Conservative: never misses a contact, but may report an obstacle
        passed at a clearance below the step's largest corner displacement
        (about 1-2 mm at the paper's speeds); :meth:`check_step` refines.

        Parameters
        ----------
        pose0, pose1 : Pose
            Consecutive poses.
        clear0 : ndarray, optional
            Clearances at ``pose0``; obstacles farther than the largest corner
            displacement plus sagitta are skipped (they cannot be reached).
        """
        if len(self.names) == 0:
            return []
        c0 = self._corners(pose0)
        c1 = self._corners(pose1)
        dphi = abs(pose1.phi - pose0.phi)
        reach = float(np.max(np.hypot(*(c1 - c0).T)))
        reach += math.sqrt(2.0) * reach / 2 * math.tan(dphi / 4) + 1e-6  # square inflation
        if clear0 is not None and dphi <= math.radians(20.0):
            cand = np.nonzero(clear0 <= reach)[0]
            if cand.size == 0:
                return []
        else:
            cand = np.arange(len(self.names))
        swept = swept_polygon(pose0, pose1, self.vehicle)
        hit = shapely.intersects(swept, self.polygons[cand])
        return [int(i) for i in cand[np.asarray(hit, dtype=bool)]]

    def check_step(
        self,
        pose_at: Callable[[float], Pose],
        dt: float,
        t0: float = 0.0,
        clear0: FloatArray | None = None,
        tol: float = 0.05,
        max_substeps: int = 4000,
        iterations: int = 30,
    ) -> Contact | None:
        """Exact-to-``tol`` collision check of one step, with the first contact.

        A coarse swept hull (:meth:`hits`) filters; on a coarse hit the step is
        split into sub-steps in which no body point moves more than ``tol``
        [mm], whose swept hulls are then conservative by at most ``tol``. The
        first sub-step that meets an obstacle is bisected for the contact time.

        Parameters
        ----------
        pose_at : callable
            ``pose_at(tau)`` is the pose ``tau`` seconds after the start of the
            step (``0 <= tau <= dt``), e.g. ``step_arc(start, v, steer, tau, vehicle)``.
        dt : float
            Step length [s].
        t0 : float
            Time at the start of the step [s] (for the reported contact time).
        clear0 : ndarray, optional
            Clearances at the start pose (enables the reach filter).
        tol : float
            Largest conservatism of the verdict [mm] (capped by ``max_substeps``).
        max_substeps : int
            Upper bound on the number of sub-steps.
        iterations : int
            Bisection steps inside the first hitting sub-step.

        Returns
        -------
        Contact or None
            ``None`` when the motion stays clear of every obstacle.
        """
        p0 = pose_at(0.0)
        p1 = pose_at(dt)
        coarse = self.hits(p0, p1, clear0)
        if not coarse:
            return None
        cand = np.asarray(coarse, dtype=np.intp)
        polys = self.polygons[cand]
        taus, poses, met_sub = self._substeps(pose_at, p0, p1, dt, polys, tol, max_substeps)
        rows = np.nonzero(met_sub.any(axis=1))[0]
        if rows.size == 0:
            return None
        j = int(rows[0])
        start = poses[j]

        def met(tau: float) -> NDArray[np.bool_]:
            return np.asarray(
                shapely.intersects(swept_polygon(start, pose_at(tau), self.vehicle), polys),
                dtype=bool,
            )

        lo, hi = float(taus[j]), float(taus[j + 1])
        if met(lo).any():  # touching at the start of the sub-step
            hi = lo
        else:
            for _ in range(iterations):
                mid = (lo + hi) / 2
                if met(mid).any():
                    hi = mid
                else:
                    lo = mid
        pose = pose_at(hi)
        flags = met(hi)
        k = int(np.argmax(flags)) if flags.any() else int(np.argmax(met_sub[j]))
        return self._contact(int(cand[k]), start, pose, t0 + hi)

    def _substeps(
        self,
        pose_at: Callable[[float], Pose],
        p0: Pose,
        p1: Pose,
        dt: float,
        polys: NDArray[np.object_],
        tol: float,
        max_substeps: int,
    ) -> tuple[FloatArray, list[Pose], NDArray[np.bool_]]:
        """Sub-steps of :meth:`check_step` in which no body point moves more than ``tol`` [mm].

        Returns their boundary times ``taus`` [s] and poses, and which sub-step
        hull meets which of ``polys`` (``(n, len(polys))``).
        """
        dphi = abs(p1.phi - p0.phi)
        chord = math.hypot(p1.x - p0.x, p1.y - p0.y)
        arc = chord * (1.0 if dphi < 1e-9 else (dphi / 2) / math.sin(min(dphi / 2, 3.0)))
        r_max = math.hypot(max(self.vehicle.L - self.vehicle.b, self.vehicle.b),
                           self.vehicle.W / 2)
        travel = arc + r_max * dphi  # bound on any body point's path length
        n = max(1, math.ceil(travel / tol), math.ceil(dphi / math.radians(10.0)))
        n = min(n, max_substeps)
        taus = np.linspace(0.0, dt, n + 1)
        poses = [pose_at(float(tau)) for tau in taus]
        xs = np.array([p.x for p in poses])
        ys = np.array([p.y for p in poses])
        ph = np.array([p.phi for p in poses])
        hulls = swept_polygons_np(xs[:-1], ys[:-1], ph[:-1], xs[1:], ys[1:], ph[1:],
                                  self.vehicle)
        met_sub = np.asarray(shapely.intersects(hulls[:, None], polys[None, :]), dtype=bool)
        return taus, poses, met_sub

    def _contact(self, idx: int, start: Pose, pose: Pose, t: float) -> Contact:
        """The :class:`Contact` with obstacle ``idx`` at ``pose`` (time ``t`` [s]).

        ``start`` is the pose at the start of the hitting sub-step.
        """
        poly = self.polygons[idx]
        region = shapely.intersection(self.vehicle.footprint(pose), poly)
        if region.is_empty:
            region = shapely.intersection(swept_polygon(start, pose, self.vehicle), poly)
        if region.is_empty:  # numerical corner case: nearest points
            region = shapely.shortest_line(self.vehicle.footprint(pose), poly)
        pt = region.representative_point()
        return Contact(self.names[idx], (float(pt.x), float(pt.y)), t, pose)


# ---------------------------------------------------------------- batch helpers
def footprint_polygons(
    x: ArrayLike, y: ArrayLike, phi: ArrayLike, vehicle: VehicleParams
) -> NDArray[np.object_]:
    """Footprint polygons of many poses (numpy object array of shapely polygons)."""
    corners = footprint_corners_np(x, y, phi, vehicle)
    return np.asarray(shapely.polygons(corners))


def swept_polygons_np(
    x0: ArrayLike,
    y0: ArrayLike,
    phi0: ArrayLike,
    x1: ArrayLike,
    y1: ArrayLike,
    phi1: ArrayLike,
    vehicle: VehicleParams,
) -> NDArray[np.object_]:
    """Swept-region polygons of many steps at once (same bound as :func:`swept_polygon`).

    Valid for per-step heading changes below ~20 deg (no sub-stepping here).
    """
    c0 = footprint_corners_np(x0, y0, phi0, vehicle)
    c1 = footprint_corners_np(x1, y1, phi1, vehicle)
    pts = np.concatenate([c0, c1], axis=-2)  # (..., 8, 2)
    dphi = np.abs(np.asarray(phi1, dtype=float) - np.asarray(phi0, dtype=float))
    c_max = np.max(np.hypot(c1[..., 0] - c0[..., 0], c1[..., 1] - c0[..., 1]), axis=-1)
    sag = np.broadcast_to(c_max / 2 * np.tan(dphi / 4), c_max.shape)
    return np.asarray(shapely.convex_hull(shapely.multipoints(_inflate(pts, sag))))


def step_reach_np(
    x0: ArrayLike,
    y0: ArrayLike,
    phi0: ArrayLike,
    x1: ArrayLike,
    y1: ArrayLike,
    phi1: ArrayLike,
    vehicle: VehicleParams,
) -> FloatArray:
    """How far [mm] beyond the start footprint the swept hull of each step can reach.

    ``c_max + sagitta`` (see the module docstring). A batch engine only needs
    the (slower) swept-hull test for vehicles whose clearance at the start
    of the step is ``<= reach``; all others cannot touch anything this step.
    """
    c0 = footprint_corners_np(x0, y0, phi0, vehicle)
    c1 = footprint_corners_np(x1, y1, phi1, vehicle)
    c_max = np.max(np.hypot(c1[..., 0] - c0[..., 0], c1[..., 1] - c0[..., 1]), axis=-1)
    dphi = np.abs(np.asarray(phi1, dtype=float) - np.asarray(phi0, dtype=float))
    return np.asarray(c_max * (1.0 + math.sqrt(2.0) / 2 * np.tan(dphi / 4)) + 1e-9, dtype=float)


def intersects_matrix(polys: ArrayLike, obstacles: ArrayLike) -> NDArray[np.bool_]:
    """``(N, M)`` booleans: polygon i meets obstacle j (touching included)."""
    p = np.asarray(polys, dtype=object).reshape(-1, 1)
    o = np.asarray(obstacles, dtype=object).reshape(1, -1)
    return np.asarray(shapely.intersects(p, o), dtype=bool)


def clearance_matrix(polys: ArrayLike, obstacles: ArrayLike) -> FloatArray:
    """``(N, M)`` distances [mm] between polygon i and obstacle j."""
    p = np.asarray(polys, dtype=object).reshape(-1, 1)
    o = np.asarray(obstacles, dtype=object).reshape(1, -1)
    return np.asarray(shapely.distance(p, o), dtype=float)
