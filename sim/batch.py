"""The vectorised closed loop: many independent worlds and vehicles ("lanes") at once.

:func:`run_batch` is :func:`sim.loop.run` for ``N`` lanes in lock step, with
numpy across lanes. Every lane has its own world (obstacles, start pose, end
of road), its own random stream, its own controller lane; all share the
vehicle, the step ``dt`` and the sensor models. Per step, in the order of
:func:`sim.loop.run` (the controller ticks every step):

1. read the sensors (held laser ranges, compass, odometer) and step the batch
   controller; a failed lane ends as ``controller_error``, a finished one as
   ``parked``;
2. lanes at their step limit end as ``timeout``;
3. apply the actuator limits and move (:func:`sim.vehicle.step_arc_np` or
   :func:`sim.vehicle.step_euler_np`);
4. collision check without tunnelling (below); a hit ends the lane as
   ``collision`` at the contact time;
5. odometer, laser scans at the scanner rate (hold in between), clearances;
6. lanes whose reference passed ``x_end`` end as ``refused``.

Finished lanes are retired by compaction, so the arrays only hold running lanes.

Collision check (same verdicts as :class:`sim.collision.CollisionChecker`)
---------------------------------------------------------------------------
Tier 1 bounds every (lane, obstacle) clearance from below: by the distance of
the axis-aligned boxes around the footprint and the obstacle, or by the
previous step's bound less the step's ``reach`` (an upper bound on the path
length of any body point during the step: ``|ds| + r_max |dphi|``), whichever
is larger. A pair whose bound exceeds the reach plus the band below cannot
meet: no tunnelling, whatever the obstacle's thickness. Tier 2 computes the
exact footprint-to-polygon distance at the end of the step, and at its start
where that one leaves the verdict open (vertex-to-edge distances, separating
axes for overlap), for the remaining pairs: an overlap at the end of the step
is a certain contact; if ``max(d0, d1) - reach > band`` no body point came
within ``band`` of the obstacle during the step, so the reference (which only
reports contacts within its tolerance ``tol = 0.05 mm``; ``band = 2 tol``)
reports none either. Everything else (a contact, or a close pass) is decided
by the reference's own :meth:`~sim.collision.CollisionChecker.check_step` on
that lane alone, which also gives the bisected contact time and point. The
verdicts therefore equal the reference's whenever the poses do.

Minimum clearances
------------------
The exact minimum per (lane, obstacle) over all poses, as the reference keeps
it, is not computed step by step: a pose whose lower bound (tier 1) is below
the minimum known so far is logged, and the log is resolved in bulk
(:class:`_ClearanceLog`: each pair's lowest bound first, then coarse-to-fine
with Lipschitz bounds along the lane's path), so the exact distance is
computed for a few percent of the poses. The minimum is that of the same
exact distances; a pose whose bound is within ``1e-9`` mm of the minimum is
not evaluated (so the minimum is exact to that).

Numerics
--------
The lanes use the vectorised functions of :mod:`sim` (``step_arc_np``, the
ray-segment formula of :func:`sim.raycast.cast_rays`,
:meth:`sim.sensors.LidarModel.measure`), which agree with the scalar
reference to the last few bits (numpy's ``sinc``/``tan`` differ from
``math``'s by an ulp). Quantisation is identical, so readings are identical
unless a true range lies within ~1e-12 mm of a rounding boundary.

Noise
-----
With ``noise=True`` each lane gets its own ``numpy.random.default_rng(seed)``
and draws in the reference's order: 6 laser values per scan (beam order of
the sensor config), then one compass value per controller tick. Because
every running lane consumes the same number of draws per step, each lane's
values are pre-drawn in blocks from its own generator, so a noisy lane sees
exactly the numbers the reference run with the same seed sees. Not
supported in the batch (use :func:`sim.loop.run`): faults, odometer slip
noise (``slip_sigma > 0``) and controller rates other than every step.

Example
-------
>>> from baliza.sim import World
>>> from baliza.sim.batch import BatchWorld
>>> bw = BatchWorld.from_worlds([World.paper(65.0, 900.0), World.paper(40.0, 800.0)])
>>> bw.n, bw.seg_a.shape[1] >= 12
(2, True)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, cast

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from baliza.sim.collision import CollisionChecker, Contact
from baliza.sim.protocol import BEAMS
from baliza.sim.sensors import BEAM_ANGLES, SensorConfig, scanner_mounts
from baliza.sim.vehicle import (
    Pose,
    VehicleParams,
    step_arc,
    step_arc_np,
    step_euler,
    step_euler_np,
    wrap_angle_np,
)
from baliza.sim.world import World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Outcome codes of :attr:`BatchResult.kind` (index into :data:`sim.loop.OUTCOME_KINDS`).
PARKED, COLLISION, REFUSED, TIMEOUT, CONTROLLER_ERROR = 0, 1, 2, 3, 4
KIND_NAMES: tuple[str, ...] = ("parked", "collision", "refused", "timeout", "controller_error")

_FAR = 1e12  # padding coordinate [mm]: padded segments and obstacles are never met
_TOL = 0.05  # the reference check_step tolerance [mm]
_BAND = 2 * _TOL  # margin [mm] within which the reference decides
#: a pose whose clearance bound is within this [mm] of the minimum so far is not evaluated
_CLEAR_EPS = 1e-9


# ------------------------------------------------------------------ geometry
@dataclass(frozen=True)
class BatchWorld:
    """The worlds of ``n`` lanes packed into arrays (padded to common sizes).

    Attributes
    ----------
    worlds : ndarray of World
        The source worlds (object array; lane ``i`` is ``worlds[i]``).
    seg_a, seg_e : ndarray, shape (n, M, 2)
        Obstacle edges per lane: start point [mm] and edge vector ``c - a``
        [mm], in the order of ``World.segments``; padding edges are
        degenerate and far away.
    poly : ndarray, shape (n, K, 4, 2)
        Obstacle corners [mm] (closing vertex dropped); padding obstacles
        are far away.
    rect : ndarray, shape (n, K, 6)
        Obstacles as rectangles ``(cx, cy, cos, sin, hx, hy)`` [mm].
    box : ndarray, shape (n, K, 4)
        Obstacle bounds ``xmin, ymin, xmax, ymax`` [mm].
    n_obstacles : ndarray of int, shape (n,)
        Real obstacles per lane.
    start : ndarray, shape (n, 3)
        Start poses ``x [mm], y [mm], phi [rad]``.
    x_end : ndarray, shape (n,)
        End of road for the reference [mm].
    row_y, front_xmin, rear_xmax : ndarray, shape (n,)
        Paper layout: parked-row centre y, front car's rearmost x, rear car's
        foremost x [mm]; NaN without a layout or without that car.
    edges_t : ndarray, shape (4, M, n)
        ``seg_a`` x, y and ``seg_e`` x, y edge-major and contiguous (the ray
        casting's layout); filled from ``seg_a``, ``seg_e`` when not given.
    ptab : ndarray, shape (14, n, K)
        Per (lane, obstacle): ``rect`` then the corner x and y of ``poly``
        (the exact distances' layout); filled when not given.
    obox : ndarray, shape (4, K, n)
        ``box`` component-major, ``inf`` for padding obstacles (tier 1's
        layout); filled from ``box`` when not given.
    """

    worlds: NDArray[np.object_]
    seg_a: FloatArray
    seg_e: FloatArray
    poly: FloatArray
    rect: FloatArray
    box: FloatArray
    n_obstacles: IntArray
    start: FloatArray
    x_end: FloatArray
    row_y: FloatArray
    front_xmin: FloatArray
    rear_xmax: FloatArray
    edges_t: FloatArray = field(default_factory=lambda: np.zeros((4, 0, 0)))
    obox: FloatArray = field(default_factory=lambda: np.zeros((4, 0, 0)))
    ptab: FloatArray = field(default_factory=lambda: np.zeros((14, 0, 0)))

    def __post_init__(self) -> None:
        if self.ptab.shape[1:] != self.rect.shape[:2]:
            pt = np.empty((14,) + self.rect.shape[:2])
            pt[:6] = self.rect.transpose(2, 0, 1)
            pt[6:10] = self.poly[..., 0].transpose(2, 0, 1)
            pt[10:14] = self.poly[..., 1].transpose(2, 0, 1)
            object.__setattr__(self, "ptab", pt)
        if self.obox.shape[1:] != self.box.shape[1::-1]:
            ob = np.ascontiguousarray(self.box.transpose(2, 1, 0))
            pad = np.arange(self.box.shape[1])[:, None] >= self.n_obstacles[None, :]
            ob[:, pad] = np.inf
            object.__setattr__(self, "obox", ob)
        if self.edges_t.shape[1:] != self.seg_a.shape[1::-1]:
            et = np.empty((4, self.seg_a.shape[1], self.seg_a.shape[0]))
            et[0] = self.seg_a[..., 0].T
            et[1] = self.seg_a[..., 1].T
            et[2] = self.seg_e[..., 0].T
            et[3] = self.seg_e[..., 1].T
            object.__setattr__(self, "edges_t", et)

    @property
    def n(self) -> int:
        """Number of lanes."""
        return len(self.worlds)

    @property
    def poly_t(self) -> FloatArray:
        """``poly`` corner-major, shape ``(4, 2, n, K)`` (a view)."""
        return np.asarray(self.poly.transpose(2, 3, 0, 1))

    @classmethod
    def from_worlds(cls, worlds: Sequence[World]) -> BatchWorld:
        """Pack ``worlds``.

        Raises
        ------
        ValueError
            If an obstacle is not a rectangle (the analytic collision tiers
            need rectangles; run such worlds with :func:`sim.loop.run`).
        """
        worlds = tuple(worlds)
        n = len(worlds)
        counts = np.array([len(w.obstacles) for w in worlds], dtype=np.int64)
        k = max(int(counts.max()) if n else 0, 1)
        geoms = [o.polygon for w in worlds for o in w.obstacles]
        names_all = [o.name for w in worlds for o in w.obstacles]
        n_geo = len(geoms)
        verts = np.zeros((n_geo, 4, 2))
        ok = np.zeros(n_geo, dtype=bool)
        if n_geo:
            garr = np.asarray(geoms, dtype=object)
            simple = (shapely.get_type_id(garr) == 3) & (shapely.get_num_interior_rings(garr) == 0)
            ring = np.full(n_geo, None, dtype=object)
            ring[simple] = shapely.get_exterior_ring(garr[simple])
            nc = np.zeros(n_geo, dtype=np.int64)
            nc[simple] = shapely.get_num_coordinates(ring[simple])
            ok = simple & (nc == 5)
            if ok.any():
                coords = shapely.get_coordinates(ring[ok]).reshape(-1, 5, 2)
                verts[ok] = coords[:, :4]
        rect_all, is_rect = _rects_of(verts)
        bad = np.flatnonzero(~(ok & is_rect))
        if bad.size:
            raise ValueError(f"obstacle {names_all[int(bad[0])]!r} is not a rectangle; "
                             "the batch loop needs rectangular obstacles")
        # obstacle slots: lane i's obstacles first, far-away unit squares after
        lane_of = np.repeat(np.arange(n), counts)
        slot = np.arange(n_geo) - np.repeat(np.cumsum(counts) - counts, counts)
        poly = np.full((n, k, 4, 2), _FAR)
        poly[..., 1, 0] += 1.0
        poly[..., 2, :] += 1.0
        poly[..., 3, 1] += 1.0
        poly[lane_of, slot] = verts
        n_obs = counts
        rect, _ = _rects_of(poly.reshape(-1, 4, 2))
        rect = rect.reshape(n, k, 6)
        rect[lane_of, slot] = rect_all
        # edges as World.segments has them (exterior rings in order), padding degenerate
        m = max(4 * k, 1)
        seg_a = np.full((n, m, 2), _FAR)
        seg_c = np.full((n, m, 2), _FAR)
        sa = seg_a.reshape(n, k, 4, 2)
        sc = seg_c.reshape(n, k, 4, 2)
        sa[lane_of, slot] = verts
        sc[lane_of, slot] = np.roll(verts, -1, axis=1)
        box = np.concatenate([poly.min(axis=2), poly.max(axis=2)], axis=-1)
        start = np.array([[w.start.x, w.start.y, w.start.phi] for w in worlds]).reshape(n, 3)
        x_end = np.array([w.x_end for w in worlds], dtype=float)
        row_y = np.full(n, np.nan)
        front = np.full(n, np.nan)
        rear = np.full(n, np.nan)
        for i, w in enumerate(worlds):
            lay = w.layout
            if lay is None:
                continue
            row_y[i] = lay.row_y
            names = w.names
            if lay.front_name in names:
                front[i] = float(poly[i, names.index(lay.front_name), :, 0].min())
            if lay.rear_name in names:
                rear[i] = float(poly[i, names.index(lay.rear_name), :, 0].max())
        warr = np.empty(n, dtype=object)
        for i, w in enumerate(worlds):
            warr[i] = w
        return cls(warr, seg_a, seg_c - seg_a, poly, rect, box, n_obs, start, x_end, row_y,
                   front, rear)

    def take(self, idx: IntArray) -> BatchWorld:
        """The lanes ``idx`` (an integer array)."""
        return BatchWorld(self.worlds[idx], self.seg_a[idx],
                          self.seg_e[idx], self.poly[idx], self.rect[idx], self.box[idx],
                          self.n_obstacles[idx], self.start[idx], self.x_end[idx],
                          self.row_y[idx], self.front_xmin[idx], self.rear_xmax[idx],
                          self.edges_t[:, :, idx], self.obox[:, :, idx], self.ptab[:, idx])


def cast_rays_lanes(origins: FloatArray, dirs: FloatArray, seg_a: FloatArray,
                    seg_e: FloatArray) -> FloatArray:
    """Per-lane :func:`sim.raycast.cast_rays`: the same formula, every lane its own edges.

    Parameters
    ----------
    origins, dirs : ndarray, shape (n, R, 2)
        Ray origins [mm] and unit directions.
    seg_a, seg_e : ndarray, shape (n, M, 2)
        Edge start points [mm] and edge vectors [mm].

    Returns
    -------
    ndarray, shape (n, R)
        Distance [mm] to the first edge hit, ``inf`` for none.
    """
    # edge-major layout (M, n, R): the reduction over edges is elementwise
    ux = dirs[..., 0]  # (n, R)
    uy = dirs[..., 1]
    ex = seg_e[..., 0].T[:, :, None]  # (M, n, 1)
    ey = seg_e[..., 1].T[:, :, None]
    wx = seg_a[..., 0].T[:, :, None] - origins[..., 0]  # (M, n, R)
    wy = seg_a[..., 1].T[:, :, None] - origins[..., 1]
    denom = ux * ey - uy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / denom
        s = (wx * uy - wy * ux) / denom
    ok = (denom != 0) & (t >= 0) & (s >= 0) & (s <= 1)
    return np.asarray(np.where(ok, t, np.inf).min(axis=0), dtype=float)


def beam_geometry(vehicle: VehicleParams,
                  names: tuple[str, ...] = BEAMS) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mount offsets ``mx, my`` [mm] and vehicle-frame angles [rad] of the named beams."""
    mounts = scanner_mounts(vehicle)
    mx = np.array([mounts[BEAM_ANGLES[nm][0]][0] for nm in names], dtype=float)
    my = np.array([mounts[BEAM_ANGLES[nm][0]][1] for nm in names], dtype=float)
    ang = np.array([BEAM_ANGLES[nm][1] for nm in names], dtype=float)
    return mx, my, ang


def beam_ranges_lanes(x: FloatArray, y: FloatArray, phi: FloatArray, vehicle: VehicleParams,
                      world: BatchWorld, names: tuple[str, ...] = BEAMS) -> FloatArray:
    """True ranges [mm] of the named beams, every lane against its own world.

    The per-lane counterpart of :func:`sim.sensors.beam_ranges_np` (same
    formulas, so the same numbers as :func:`sim.sensors.true_ranges`, and as
    :func:`cast_rays_lanes`). Beams of one scanner share the origin terms
    (``w = a - o`` and ``cross(w, e)``), beams of one direction the
    denominator; the ``denom != 0`` test is implied (``s = x / 0`` is never
    in [0, 1]).

    Returns
    -------
    ndarray, shape (n, len(names))
        ``inf`` where the beam hits nothing.
    """
    mx, my, ang = beam_geometry(vehicle, names)
    n = x.shape[0]
    out = np.empty((n, len(names)))
    ax, ay, ex, ey = world.edges_t  # (M, n) each
    m = ax.shape[0]
    if n == 0 or m == 0:
        out[:] = np.inf
        return out
    c = np.cos(phi)
    s = np.sin(phi)
    origin: dict[tuple[float, float], tuple[FloatArray, FloatArray, FloatArray]] = {}
    denoms: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}
    t = np.empty((m, n))
    sv = np.empty((m, n))
    tmp = np.empty((m, n))
    ok = np.empty((m, n), dtype=bool)
    ok2 = np.empty((m, n), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for j in range(len(names)):
            key = (float(mx[j]), float(my[j]))
            if key not in origin:
                ox = x + c * mx[j] - s * my[j]
                oy = y + s * mx[j] + c * my[j]
                wx = ax - ox
                wy = ay - oy
                nt = wx * ey
                nt -= wy * ex  # cross(w, e)
                origin[key] = (wx, wy, nt)
            wx, wy, nt = origin[key]
            if float(ang[j]) not in denoms:
                a = phi + ang[j]
                ux = np.cos(a)
                uy = np.sin(a)
                den = ux * ey
                np.multiply(uy, ex, out=tmp)
                den -= tmp  # cross(u, e)
                denoms[float(ang[j])] = (ux, uy, den)
            ux, uy, den = denoms[float(ang[j])]
            np.divide(nt, den, out=t)
            np.multiply(wx, uy, out=sv)
            np.multiply(wy, ux, out=tmp)
            sv -= tmp
            sv /= den  # cross(w, u) / cross(u, e)
            np.greater_equal(t, 0.0, out=ok)
            np.greater_equal(sv, 0.0, out=ok2)
            ok &= ok2
            np.less_equal(sv, 1.0, out=ok2)
            ok &= ok2
            np.where(ok, t, np.inf).min(axis=0, out=out[:, j])  # faster than t[~ok] = inf
    return out


def footprint_boxes(x: FloatArray, y: FloatArray, phi: FloatArray,
                    vehicle: VehicleParams) -> FloatArray:
    """Axis-aligned bounds ``(n, 4)`` [mm] of the footprints (exact for a rectangle)."""
    c, s = np.cos(phi), np.sin(phi)
    off = vehicle.centre_offset
    cx = x + c * off
    cy = y + s * off
    ac, as_ = np.abs(c), np.abs(s)
    hx = ac * (vehicle.L / 2) + as_ * (vehicle.W / 2)
    hy = as_ * (vehicle.L / 2) + ac * (vehicle.W / 2)
    return np.stack([cx - hx, cy - hy, cx + hx, cy + hy], axis=-1)


def box_lower_bounds(x: FloatArray, y: FloatArray, phi: FloatArray, vehicle: VehicleParams,
                     world: BatchWorld) -> FloatArray:
    """Lower bounds ``(K, n)`` [mm] of the clearances: footprint box to obstacle box.

    :func:`box_distance` of :func:`footprint_boxes` (up to rounding),
    transposed (lanes along the contiguous axis), ``inf`` for padding
    obstacles, in fewer array operations.
    """
    c, s = np.cos(phi), np.sin(phi)
    off = vehicle.centre_offset
    cx = x + c * off
    cy = y + s * off
    np.abs(c, out=c)
    np.abs(s, out=s)
    hx = c * (vehicle.L / 2) + s * (vehicle.W / 2)
    hy = s * (vehicle.L / 2) + c * (vehicle.W / 2)
    x0, y0, x1, y1 = world.obox
    gx = np.maximum(x0 - cx, cx - x1)
    gx -= hx
    np.maximum(gx, 0.0, out=gx)
    gy = np.maximum(y0 - cy, cy - y1)
    gy -= hy
    np.maximum(gy, 0.0, out=gy)
    gx *= gx
    gy *= gy
    gx += gy
    return np.asarray(np.sqrt(gx, out=gx), dtype=float)  # np.hypot is several times slower


def box_distance(fb: FloatArray, ob: FloatArray) -> FloatArray:
    """Distance [mm] between boxes ``fb (n, 4)`` and ``ob (n, K, 4)``: a clearance lower bound."""
    gx = np.maximum(ob[..., 0] - fb[:, None, 2], fb[:, None, 0] - ob[..., 2])
    gy = np.maximum(ob[..., 1] - fb[:, None, 3], fb[:, None, 1] - ob[..., 3])
    gx = np.maximum(gx, 0.0)
    gy = np.maximum(gy, 0.0)
    return np.asarray(np.sqrt(gx * gx + gy * gy), dtype=float)


def _rects_of(verts: FloatArray) -> tuple[FloatArray, BoolArray]:
    """:func:`_rect_of` of many quadrilaterals ``(P, 4, 2)``: rectangles ``(P, 6)``, valid mask."""
    v0, v1, v2, v3 = (verts[:, j] for j in range(4))
    e0 = v1 - v0
    e1 = v2 - v1
    n0 = np.hypot(e0[:, 0], e0[:, 1])
    n1 = np.hypot(e1[:, 0], e1[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        dot = e0[:, 0] * e1[:, 0] + e0[:, 1] * e1[:, 1]
        valid = (n0 > 0) & (n1 > 0) & (np.abs(dot) <= 1e-9 * n0 * n1)
        valid &= np.abs(v3 - v0 - e1).max(axis=1) <= 1e-9 * np.maximum(n0, n1)
        out = np.empty((verts.shape[0], 6))
        out[:, :2] = verts.mean(axis=1)
        out[:, 2] = e0[:, 0] / n0
        out[:, 3] = e0[:, 1] / n0
        out[:, 4] = n0 / 2
        out[:, 5] = n1 / 2
    return out, np.asarray(valid, dtype=bool)


def _rect_of(verts: FloatArray) -> FloatArray | None:
    """``(cx, cy, cos, sin, hx, hy)`` of a rectangle given by 4 vertices, else ``None``."""
    if verts.shape[0] != 4:
        return None
    e0 = verts[1] - verts[0]
    e1 = verts[2] - verts[1]
    n0, n1 = math.hypot(*e0), math.hypot(*e1)
    if n0 == 0 or n1 == 0 or abs(float(e0 @ e1)) > 1e-9 * n0 * n1:
        return None
    if np.abs(verts[3] - verts[0] - e1).max() > 1e-9 * max(n0, n1):
        return None
    c, s = e0 / n0
    centre = verts.mean(axis=0)
    return np.array([centre[0], centre[1], c, s, n0 / 2, n1 / 2])


def _one_way(px: FloatArray, py: FloatArray, rect: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Squared distance of the nearest of the points ``(4, P)`` to the rectangles ``(P, 6)``,
    and whether an axis of the rectangle separates it from the points."""
    return _one_way_rows(px, py, *(np.ascontiguousarray(rect[:, j]) for j in range(6)))


def _one_way_rows(px: FloatArray, py: FloatArray, cx: Any, cy: Any, c: Any, s: Any, hx: Any,
                  hy: Any) -> tuple[FloatArray, BoolArray]:
    """:func:`_one_way` with the rectangles given by their fields (arrays ``(P,)`` or scalars)."""
    dx = px - cx
    dy = py - cy
    qx = dx * c + dy * s
    qy = dy * c - dx * s
    ex = np.maximum(np.abs(qx) - hx, 0.0)
    ey = np.maximum(np.abs(qy) - hy, 0.0)
    d2 = (ex * ex + ey * ey).min(axis=0)
    sep = (qx.max(axis=0) < -hx) | (qx.min(axis=0) > hx) | (qy.max(axis=0) < -hy) \
        | (qy.min(axis=0) > hy)
    return np.asarray(d2, dtype=float), np.asarray(sep, dtype=bool)


def rect_distance(ra: FloatArray, ca: FloatArray, rb: FloatArray, cb: FloatArray) -> FloatArray:
    """Exact distance [mm] between rectangles; 0 when they meet (touching included).

    Parameters
    ----------
    ra, rb : ndarray, shape (P, 6)
        Rectangles ``(cx, cy, cos, sin, hx, hy)`` [mm].
    ca, cb : ndarray, shape (4, 2, P)
        Their corners [mm], corner-major (``ca[k, 0]`` are the x of corner k).

    Notes
    -----
    For disjoint convex polygons the nearest points include a vertex of one
    of them, so the distance is the smallest corner-to-rectangle distance
    both ways; overlap is decided by the four separating axes.
    """
    da, sa = _one_way(ca[:, 0], ca[:, 1], rb)
    db, sb = _one_way(cb[:, 0], cb[:, 1], ra)
    d = np.sqrt(np.minimum(da, db))
    return np.asarray(np.where(sa | sb, d, 0.0), dtype=float)


def footprint_rects(x: FloatArray, y: FloatArray, phi: FloatArray,
                    vehicle: VehicleParams) -> tuple[FloatArray, FloatArray]:
    """Footprints as rectangles ``(P, 6)`` and their corners ``(4, 2, P)`` [mm]."""
    c, s = np.cos(phi), np.sin(phi)
    off = vehicle.centre_offset
    rect = np.empty((x.shape[0], 6))
    rect[:, 0] = x + c * off
    rect[:, 1] = y + s * off
    rect[:, 2] = c
    rect[:, 3] = s
    rect[:, 4] = vehicle.L / 2
    rect[:, 5] = vehicle.W / 2
    return rect, _corners_cs(x, y, c, s, vehicle)


def _corners_cs(x: FloatArray, y: FloatArray, c: FloatArray, s: FloatArray,
                vehicle: VehicleParams) -> FloatArray:
    """Corners ``(4, 2, P)`` (as :meth:`VehicleParams.corners`, corner-major)."""
    hw = vehicle.W / 2
    lx = np.array([-vehicle.b, vehicle.L - vehicle.b, vehicle.L - vehicle.b, -vehicle.b])[:, None]
    ly = np.array([-hw, -hw, hw, hw])[:, None]
    out = np.empty((4, 2, x.shape[0]))
    out[:, 0] = x + c * lx - s * ly
    out[:, 1] = y + s * lx + c * ly
    return out


def footprint_corners(x: FloatArray, y: FloatArray, phi: FloatArray,
                      vehicle: VehicleParams) -> FloatArray:
    """Footprint corners ``(n, 4, 2)`` [mm] (as :meth:`VehicleParams.corners`)."""
    return np.ascontiguousarray(
        _corners_cs(x, y, np.cos(phi), np.sin(phi), vehicle).transpose(2, 0, 1))


def pair_distances(x: FloatArray, y: FloatArray, phi: FloatArray, vehicle: VehicleParams,
                   world: BatchWorld, li: IntArray, oi: IntArray) -> FloatArray:
    """Exact distances [mm] of footprints ``li`` (poses given per pair) to obstacles ``oi``."""
    c, s = np.cos(phi), np.sin(phi)
    off = vehicle.centre_offset
    ca = _corners_cs(x, y, c, s, vehicle)
    k = world.ptab.shape[2]
    tab = np.take(world.ptab.reshape(14, -1), li * k + oi, axis=1)  # (14, P)
    da, sa = _one_way_rows(ca[:, 0], ca[:, 1], *tab[:6])
    db, sb = _one_way_rows(tab[6:10], tab[10:14], x + c * off, y + s * off, c, s,
                           vehicle.L / 2, vehicle.W / 2)
    d = np.sqrt(np.minimum(da, db))
    return np.asarray(np.where(sa | sb, d, 0.0), dtype=float)


def clearances(x: FloatArray, y: FloatArray, phi: FloatArray, vehicle: VehicleParams,
               world: BatchWorld) -> FloatArray:
    """Exact footprint-to-obstacle distances ``(n, K)`` [mm] (``inf`` for padding)."""
    n, k = world.rect.shape[:2]
    li = np.repeat(np.arange(n), k)
    oi = np.tile(np.arange(k), n)
    d = pair_distances(x[li], y[li], phi[li], vehicle, world, li, oi).reshape(n, k)
    pad = np.arange(k)[None, :] >= world.n_obstacles[:, None]
    return np.asarray(np.where(pad, np.inf, d), dtype=float)


# ------------------------------------------------------------------ clearances
class _ClearanceLog:
    """Deferred exact minimum clearances: poses logged with lower bounds, resolved in bulk.

    A logged pair ``(lane, obstacle)`` at a pose carries a lower bound ``lo``
    of its exact clearance there and the lane's cumulative reach ``c`` (the
    sum of the steps' reaches up to that pose, so two poses of a lane differ
    in clearance by at most the difference of their ``c``). :meth:`flush`
    sorts each group's poses in time and resolves them coarse to fine: it
    computes the exact distance (:func:`pair_distances`) of every ``m``-th
    pose still open and of each group's lowest bound, lowers the group's
    minimum, raises every other pose's bound to what its evaluated (or
    bounded) grid neighbours imply, ``b_j - |c_k - c_j|``, and drops the poses
    whose bound is not below the minimum (they cannot lower it). The last
    level evaluates every pose left. The result is the exact minimum over
    all logged poses, the same number the per-step evaluation gives.
    """

    #: slack [mm] taken off the Lipschitz bounds against rounding of the sums of reaches
    SLACK = 1e-7

    #: logged pairs that trigger a flush
    LIMIT = 250_000

    def __init__(self, world: BatchWorld, vehicle: VehicleParams, minima: FloatArray,
                 limit: int | None = None, levels: tuple[int, ...] = (32, 8, 2)) -> None:
        self.world = world
        self.vehicle = vehicle
        self.minima = minima  # (n_all, K), updated in place
        self.k = minima.shape[1]
        self.limit = self.LIMIT if limit is None else limit
        self.levels = levels
        # the log: group g = lane * K + obstacle, then x, y, phi, bound, cumulative reach
        cap = self.limit + minima.size
        self.g = np.empty(cap, dtype=np.int64)
        self.f = np.empty((5, cap))
        self.size = 0
        self.evaluated = 0

    def add(self, lane: IntArray, li: IntArray, oi: IntArray, x: FloatArray, y: FloatArray,
            phi: FloatArray, lower: FloatArray, c: FloatArray) -> bool:
        """Log the pairs ``(li, oi)`` of the running lanes (``lane``: their global ids).

        ``x, y, phi, c`` are per running lane, ``lower`` per (obstacle, lane).
        Returns whether the log was flushed (the minima changed).
        """
        p, m = self.size, li.shape[0]
        if p + m > self.g.shape[0]:
            self.flush()
            p = 0
        g = self.g[p:p + m]
        np.take(lane, li, out=g)
        g *= self.k
        g += oi
        f = self.f[:, p:p + m]
        np.take(x, li, out=f[0])
        np.take(y, li, out=f[1])
        np.take(phi, li, out=f[2])
        np.take(lower.reshape(-1), oi * lower.shape[1] + li, out=f[3])
        np.take(c, li, out=f[4])
        self.size = p + m
        if self.size >= self.limit:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Resolve every logged pose into :attr:`minima`."""
        if self.size == 0:
            return
        g = self.g[:self.size]  # views: only gathered copies are written below
        x, y, phi, b, c = self.f[:, :self.size]
        self.size = 0
        flat = self.minima.reshape(-1)
        # each group's lowest bound first: often the minimum, which rules out the rest
        best = np.full(flat.shape[0], np.inf)
        np.minimum.at(best, g, b)
        first = np.flatnonzero(b == best[g])
        first = first[np.unique(g[first], return_index=True)[1]]  # one per group (ties)
        self._exact(flat, g[first], x[first], y[first], phi[first])
        open_ = b < flat[g] - _CLEAR_EPS
        open_[first] = False
        keep = np.flatnonzero(open_)
        if keep.size == 0:
            return
        # group by pair, in time order (the log is appended in time order)
        keep = keep[np.argsort(g[keep], kind="stable")]
        g, x, y, phi, b, c = g[keep], x[keep], y[keep], phi[keep], b[keep], c[keep]
        p = g.shape[0]
        pos = np.arange(p)
        head = np.ones(p, dtype=bool)
        head[1:] = g[1:] != g[:-1]
        start = np.maximum.accumulate(np.where(head, pos, 0))
        rank = pos - start
        ends = np.flatnonzero(np.append(head[1:], True))
        last = np.repeat(ends, np.diff(np.append(-1, ends)))  # last position of the group
        is_open = np.ones(p, dtype=bool)  # not evaluated and not ruled out
        for m in self.levels:
            if not is_open.any():
                return
            idx = np.flatnonzero(is_open & (rank % m == 0))
            if idx.size:
                b[idx] = self._exact(flat, g[idx], x[idx], y[idx], phi[idx])
                is_open[idx] = False
            # bounds from the grid neighbours (evaluated: exact; else their bound)
            prev = pos - rank % m
            nxt = np.minimum(prev + m, last)
            with np.errstate(invalid="ignore"):
                bp = b[prev] - (c - c[prev]) - self.SLACK
                bn = b[nxt] - (c[nxt] - c) - self.SLACK
            np.maximum(b, bp, out=b, where=is_open)
            np.maximum(b, bn, out=b, where=is_open)
            is_open &= b < flat[g] - _CLEAR_EPS
        idx = np.flatnonzero(is_open)
        self._exact(flat, g[idx], x[idx], y[idx], phi[idx])

    def _exact(self, flat: FloatArray, g: IntArray, x: FloatArray, y: FloatArray,
               phi: FloatArray) -> FloatArray:
        li, oi = np.divmod(g, self.k)
        d = pair_distances(x, y, phi, self.vehicle, self.world, li, oi)
        np.minimum.at(flat, g, d)
        self.evaluated += d.shape[0]
        return d


# ------------------------------------------------------------------ noise
class _Presampled:
    """Per-lane standard normals pre-drawn from each lane's own generator.

    Duck-types the one ``Generator`` method the sensor models call,
    ``standard_normal(shape)``, returning for a shape ``(n, k)`` (or ``(n,)``)
    the next ``k`` (or 1) values of every lane's stream.
    """

    def __init__(self, seeds: Sequence[int | None], block: int = 512) -> None:
        self.gens = [np.random.default_rng(s) for s in seeds]
        self.block = block
        self.buf = np.empty((len(self.gens), 0))
        self.pos = 0

    def _need(self, k: int) -> None:
        if self.pos + k <= self.buf.shape[1]:
            return
        fresh = np.stack([g.standard_normal(self.block) for g in self.gens]) if self.gens \
            else np.empty((0, self.block))
        self.buf = np.concatenate([self.buf[:, self.pos:], fresh], axis=1)
        self.pos = 0

    def standard_normal(self, shape: Any = None) -> FloatArray:
        shp = (shape,) if isinstance(shape, int) else tuple(shape)
        k = 1 if len(shp) == 1 else int(np.prod(shp[1:]))
        self._need(k)
        out = self.buf[:, self.pos:self.pos + k]
        self.pos += k
        return np.asarray(out.reshape(shp), dtype=float)

    def take(self, idx: IntArray) -> None:
        self.gens = [self.gens[int(i)] for i in idx]
        self.buf = self.buf[idx]


# ------------------------------------------------------------------ controller protocol
class BatchCommand(Protocol):
    """What a batch controller answers per tick (arrays over its lanes)."""

    @property
    def speed(self) -> FloatArray:
        """Commanded speed [mm/s]."""
        ...

    @property
    def steer(self) -> FloatArray:
        """Commanded steering [rad]."""
        ...

    @property
    def fired(self) -> IntArray:
        """Code of the transition fired, ``-1`` for none."""
        ...

    @property
    def failed(self) -> BoolArray:
        """Lanes whose tick failed (they end as ``controller_error``)."""
        ...


class BatchController(Protocol):
    """What :func:`run_batch` needs of a batch controller.

    For instance :class:`fsm.batch.KernelController`. States and transitions
    are integer codes (names in ``state_names``); ``fired`` is ``-1`` where
    no transition fired.
    """

    @property
    def state_names(self) -> Sequence[str]:
        """State names, indexed by state code."""
        ...

    def reset(self, n: int) -> None:
        """Start ``n`` lanes in the initial state."""
        ...

    @property
    def states(self) -> IntArray:
        """Current state code of every lane."""
        ...

    @property
    def finished(self) -> BoolArray:
        """Lanes in a final state."""
        ...

    def step(self, readings: Mapping[str, Any], t: float) -> BatchCommand:
        """One tick of every lane."""
        ...

    def take(self, idx: IntArray) -> None:
        """Keep only the lanes ``idx`` (compaction)."""
        ...

    # Optional: ``reads``, the set of reading names the controller ever reads;
    # beams outside it are not cast (their readings are NaN, the noise draws
    # are the same).


# ------------------------------------------------------------------ result
@dataclass
class BatchResult:
    """Per-lane results of :func:`run_batch` (arrays indexed by lane).

    Attributes
    ----------
    kind : ndarray of int
        Outcome code; ``KIND_NAMES[kind]`` is the :data:`sim.loop.OUTCOME_KINDS` name.
    time_s : ndarray
        Simulated time at the end [s] (contact time for a collision).
    x, y, phi : ndarray
        Final pose [mm, mm, rad] (at the contact for a collision).
    state : ndarray of int
        Controller state code at the end (the state the reference reports).
    last_fired : ndarray of int
        Last transition code fired (``-1`` none).
    first_change_t : ndarray
        Time of the first state change [s] (NaN if none).
    ticks : ndarray of int
        Steps simulated.
    min_clearance : ndarray, shape (n, K)
        Smallest footprint-to-obstacle distance per obstacle [mm] (``inf``
        for padding obstacles).
    contact_obstacle : ndarray of int
        Index of the obstacle hit (``-1`` none); ``contact_point`` its point [mm].
    collision_state, collision_last : ndarray of int
        Controller state and last transition at the contact.
    heading_error, lateral_offset, gap_front, gap_rear, centring_error : ndarray
        Final-pose metrics as :func:`sim.metrics.final_metrics` [rad, mm].
    reference_checks : int
        How many lane-steps were decided by the reference collision check.
    """

    kind: IntArray
    time_s: FloatArray
    x: FloatArray
    y: FloatArray
    phi: FloatArray
    state: IntArray
    last_fired: IntArray
    first_change_t: FloatArray
    ticks: IntArray
    min_clearance: FloatArray
    contact_obstacle: IntArray
    contact_point: FloatArray
    collision_state: IntArray
    collision_last: IntArray
    heading_error: FloatArray = field(default_factory=lambda: np.zeros(0))
    lateral_offset: FloatArray = field(default_factory=lambda: np.zeros(0))
    gap_front: FloatArray = field(default_factory=lambda: np.zeros(0))
    gap_rear: FloatArray = field(default_factory=lambda: np.zeros(0))
    centring_error: FloatArray = field(default_factory=lambda: np.zeros(0))
    reference_checks: int = 0

    @property
    def n(self) -> int:
        """Number of lanes."""
        return int(self.kind.shape[0])

    def kinds(self) -> list[str]:
        """Outcome names per lane."""
        return [KIND_NAMES[int(k)] for k in self.kind]

    @property
    def maneuver_time_s(self) -> FloatArray:
        """Time from the first state change to the end [s] (NaN if none)."""
        return np.asarray(self.time_s - self.first_change_t, dtype=float)


def empty_result(n: int, k: int) -> BatchResult:
    """A result of ``n`` lanes and ``k`` obstacle columns with nothing filled in."""
    return BatchResult(
        kind=np.full(n, -1, dtype=np.int64), time_s=np.full(n, np.nan), x=np.full(n, np.nan),
        y=np.full(n, np.nan), phi=np.full(n, np.nan), state=np.full(n, -1, dtype=np.int64),
        last_fired=np.full(n, -1, dtype=np.int64), first_change_t=np.full(n, np.nan),
        ticks=np.zeros(n, dtype=np.int64), min_clearance=np.full((n, k), np.inf),
        contact_obstacle=np.full(n, -1, dtype=np.int64), contact_point=np.full((n, 2), np.nan),
        collision_state=np.full(n, -1, dtype=np.int64),
        collision_last=np.full(n, -1, dtype=np.int64),
    )


def final_metrics_lanes(res: BatchResult, world: BatchWorld, vehicle: VehicleParams) -> None:
    """Fill the final-pose metrics of ``res`` (vectorised :func:`sim.metrics.final_metrics`)."""
    res.heading_error = wrap_angle_np(res.phi)
    off = vehicle.centre_offset
    cy = res.y + np.sin(res.phi) * off + np.cos(res.phi) * 0.0
    res.lateral_offset = np.asarray(cy - world.row_y, dtype=float)
    corners = footprint_corners(res.x, res.y, res.phi, vehicle)
    xmin = corners[..., 0].min(axis=1)
    xmax = corners[..., 0].max(axis=1)
    res.gap_front = np.asarray(world.front_xmin - xmax, dtype=float)
    res.gap_rear = np.asarray(xmin - world.rear_xmax, dtype=float)
    res.centring_error = (res.gap_front - res.gap_rear) / 2


# ------------------------------------------------------------------ the loop
def run_batch(
    controller: BatchController,
    worlds: Sequence[World] | BatchWorld,
    *,
    vehicle: VehicleParams | None = None,
    dt: float = 0.02,
    t_max: float | ArrayLike = 120.0,
    noise: bool = False,
    seeds: Sequence[int | None] | None = None,
    sensors: SensorConfig | None = None,
    integrator: Literal["arc", "euler"] = "arc",
    track_clearance: bool = True,
) -> BatchResult:
    """Drive ``controller``'s lanes, lane ``i`` in ``worlds[i]``, until every lane has ended.

    Parameters
    ----------
    controller : BatchController
        It is ``reset(n)`` first.
    worlds : sequence of World or BatchWorld
        One world per lane (convex obstacles).
    vehicle : VehicleParams, optional
        The moving vehicle of every lane; default ``worlds[0].vehicle``.
    dt : float
        Simulator step [s], all lanes.
    t_max : float or array_like
        Time limit [s], scalar or per lane.
    noise : bool
        Sensor noise (Gaussian laser and compass noise) on.
    seeds : sequence of int, optional
        Seed per lane (default 0 for every lane), as ``sim.loop.run(seed=...)``.
    sensors : SensorConfig, optional
        Sensor models (default datasheet values).
    integrator : {"arc", "euler"}
    track_clearance : bool
        Keep the exact minimum clearance per obstacle (as the reference; see
        *Minimum clearances* in the module docstring). Off, ``min_clearance``
        holds only what the collision tiers computed (an upper bound of the
        true minimum; exact below a few mm, where the tiers look) and the run
        is faster; collision verdicts are unchanged.

    Returns
    -------
    BatchResult
    """
    bw = worlds if isinstance(worlds, BatchWorld) else BatchWorld.from_worlds(worlds)
    n_all = bw.n
    veh = vehicle if vehicle is not None else (bw.worlds[0].vehicle if n_all else
                                               VehicleParams())
    cfg = sensors if sensors is not None else SensorConfig()
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    tmax = np.broadcast_to(np.asarray(t_max, dtype=float), (n_all,))
    if not np.all(np.isfinite(tmax) & (tmax >= 0)):
        raise ValueError("t_max must be finite and >= 0")
    if noise and cfg.odometer.slip_sigma > 0:
        raise ValueError("run_batch does not model odometer slip noise; use sim.loop.run")
    step_np = step_arc_np if integrator == "arc" else step_euler_np
    step_scalar = step_arc if integrator == "arc" else step_euler
    k_obs = bw.poly.shape[1]
    res = empty_result(n_all, k_obs)
    if n_all == 0:
        return res
    lidar, compass, odo = cfg.lidar, cfg.compass, cfg.odometer
    beams = cfg.beams
    reads = getattr(controller, "reads", None)
    cast_beams = tuple(b for b in beams if reads is None or b in reads)
    cast_cols = np.array([beams.index(b) for b in cast_beams], dtype=np.int64)

    def scan(x: FloatArray, y: FloatArray, phi: FloatArray, world: BatchWorld) -> FloatArray:
        """Readings ``(beams, n)``; beams the controller never reads are not cast (no return)."""
        true = np.full((x.shape[0], len(beams)), np.inf)
        if cast_beams:
            true[:, cast_cols] = beam_ranges_lanes(x, y, phi, veh, world, cast_beams)
        # measured lane-major (the noise draws' order), kept beam-major (contiguous readings)
        return np.ascontiguousarray(lidar.measure(true, meas_rng).T)
    rng: _Presampled | None = None
    if noise:
        rng = _Presampled(list(seeds) if seeds is not None else [0] * n_all)
    meas_rng = cast(np.random.Generator, rng) if rng is not None else None
    scan_period = None if lidar.scan_rate_hz is None else 1.0 / lidar.scan_rate_hz
    checkers: dict[int, CollisionChecker] = {}
    r_max = math.hypot(max(veh.L - veh.b, veh.b), veh.W / 2)

    # -- lane arrays (compacted as lanes end) -------------------------------
    lane = np.arange(n_all, dtype=np.int64)
    x = bw.start[:, 0].copy()
    y = bw.start[:, 1].copy()
    phi = bw.start[:, 2].copy()
    s_meas = np.zeros(n_all)
    n_steps = np.floor(tmax / dt + 1e-9).astype(np.int64)
    steer_prev = np.full(n_all, np.nan)
    first_change = np.full(n_all, np.nan)
    last_fired = np.full(n_all, -1, dtype=np.int64)
    controller.reset(n_all)
    state = np.asarray(controller.states, dtype=np.int64).copy()
    world = bw

    # initial scan, clearances and start collisions
    ranges = scan(x, y, phi, world)
    scan_index = 1
    next_scan = scan_index * scan_period if scan_period is not None else 0.0
    clear = clearances(x, y, phi, veh, world)
    res.min_clearance[:] = clear  # the exact minima (global lanes); see _ClearanceLog
    min_clear = clear.copy()  # per running lane: an upper bound of its exact minimum so far
    # a lower bound of the current clearance per (obstacle, lane), lanes contiguous
    lower = np.ascontiguousarray(clear.T)
    creach = np.zeros(n_all)  # per lane, the sum of the steps' reaches (see _ClearanceLog)
    log = _ClearanceLog(bw, veh, res.min_clearance) if track_clearance else None

    def retire(mask: BoolArray, kind: int, t_end: FloatArray | float) -> None:
        ids = lane[mask]
        res.kind[ids] = kind
        res.time_s[ids] = np.broadcast_to(np.asarray(t_end, dtype=float), lane.shape)[mask]
        res.x[ids] = x[mask]
        res.y[ids] = y[mask]
        res.phi[ids] = phi[mask]
        res.state[ids] = state[mask]
        res.last_fired[ids] = last_fired[mask]
        res.first_change_t[ids] = first_change[mask]

    start_hit = np.asarray((clear <= 0.0).any(axis=1), dtype=bool)
    if start_hit.any():
        idx = np.flatnonzero(start_hit)
        for i in idx:
            w = world.worlds[int(i)]
            chk = CollisionChecker(w, veh)
            pose = Pose(float(x[i]), float(y[i]), float(phi[i]))
            c = chk.clearance(pose)
            hit = int(np.flatnonzero(c <= 0.0)[0]) if (c <= 0.0).any() else \
                int(np.argmin(clear[i]))
            region = veh.footprint(pose).intersection(chk.polygons[hit])
            pt = region.representative_point()
            res.contact_obstacle[lane[i]] = hit
            res.contact_point[lane[i]] = (float(pt.x), float(pt.y))
            res.collision_state[lane[i]] = state[i]
        retire(start_hit, COLLISION, 0.0)

    ref_checks = 0
    alive = ~start_hit
    thr = np.ascontiguousarray((min_clear - _CLEAR_EPS).T)  # logged when the bound is below
    k = 0
    v_max, theta_max = veh.v_max, veh.theta_max
    while True:
        # -- compaction ------------------------------------------------------
        if not alive.all():
            res.ticks[lane[~alive]] = k
            keep = np.flatnonzero(alive)
            if keep.size == 0:
                break
            lane, x, y, phi, s_meas = lane[keep], x[keep], y[keep], phi[keep], s_meas[keep]
            n_steps, steer_prev = n_steps[keep], steer_prev[keep]
            first_change, last_fired, state = first_change[keep], last_fired[keep], state[keep]
            ranges, thr, lower = ranges[:, keep], thr[:, keep], lower[:, keep]
            creach = creach[keep]
            world = world.take(keep)
            controller.take(keep)
            if rng is not None:
                rng.take(keep)
            checkers = {}
        n = lane.shape[0]
        alive = np.ones(n, dtype=bool)
        some_dead = False  # whether a lane ended in this step (else alive is all True)
        t = k * dt
        # -- 1. controller tick ----------------------------------------------------
        readings: dict[str, FloatArray] = dict(zip(beams, ranges, strict=True))
        if rng is not None:
            z = rng.standard_normal((n,))
            readings["heading"] = wrap_angle_np(phi + compass.sigma * z)
        else:
            readings["heading"] = wrap_angle_np(phi + 0.0)
        if odo.tick_mm == 1.0:  # x / 1.0 and 1.0 * x are exact: the same numbers, two ops less
            readings["odometer"] = np.floor(s_meas + 1e-9)
        else:
            readings["odometer"] = (odo.tick_mm * np.floor(s_meas / odo.tick_mm + 1e-9)
                                    if odo.tick_mm > 0 else s_meas.copy())
        cmd = controller.step(readings, t)
        new_state = np.asarray(controller.states, dtype=np.int64)
        fired = np.asarray(cmd.fired, dtype=np.int64)
        np.copyto(last_fired, fired, where=fired >= 0)
        changed = new_state != state
        changed &= np.isnan(first_change)
        first_change[changed] = t
        state = new_state.copy()
        speed = np.asarray(cmd.speed, dtype=float)
        steer = np.asarray(cmd.steer, dtype=float)
        failed = np.isfinite(speed)
        failed &= np.isfinite(steer)
        np.logical_not(failed, out=failed)
        failed |= np.asarray(cmd.failed, dtype=bool)
        finished = np.asarray(controller.finished, dtype=bool) & ~failed
        if failed.any():
            retire(failed, CONTROLLER_ERROR, t)
            alive &= ~failed
            some_dead = True
        if finished.any():
            retire(finished, PARKED, t)
            alive &= ~finished
            some_dead = True
        # -- 2. timeout ----------------------------------------------------------------
        over = k >= n_steps
        if over.any():
            over &= alive
            if over.any():
                retire(over, TIMEOUT, t)
                alive &= ~over
                some_dead = True
        if some_dead and not alive.any():
            continue
        # -- 3. limits and motion -------------------------------------------------
        if some_dead:
            v = np.where(alive, speed, 0.0)
            th = np.where(alive, steer, 0.0)
        else:
            v, th = speed, steer
        v = np.minimum(np.maximum(v, -v_max), v_max)  # np.clip, without its overhead
        if veh.steer_rate_max is not None:
            dmax = veh.steer_rate_max * dt
            has_prev = ~np.isnan(steer_prev)
            th = np.where(has_prev, np.clip(th, steer_prev - dmax, steer_prev + dmax), th)
        th = np.minimum(np.maximum(th, -theta_max), theta_max)
        x1, y1, phi1 = step_np(x, y, phi, v, th, dt, veh.l)
        # -- 4. collisions ------------------------------------------------------------
        reach = np.abs(phi1 - phi)
        reach *= r_max
        reach += np.abs(v) * dt
        creach = creach + reach
        cand = lower <= reach + (_BAND + 1e-6)
        if some_dead:
            cand &= alive
        lower1 = box_lower_bounds(x1, y1, phi1, veh, world)
        d1_exact = None
        if cand.any():
            decide = np.zeros(n, dtype=bool)  # lanes for the reference check
            oi, li = np.nonzero(cand)
            d1 = pair_distances(x1[li], y1[li], phi1[li], veh, world, li, oi)
            # max(d0, d1) - reach > band when already d1 - reach > band: d0 only for the rest
            near = np.flatnonzero(d1 - reach[li] <= _BAND)
            if near.size:
                ln, on = li[near], oi[near]
                d0 = pair_distances(x[ln], y[ln], phi[ln], veh, world, ln, on)
                d1n = d1[near]
                close = (d1n <= 0.0) | (np.maximum(d0, d1n) - reach[ln] <= _BAND)
                decide[ln[close]] = True
            d1_exact = (li, oi, d1)
            for i in np.flatnonzero(decide):
                ref_checks += 1
                contact = _reference_check(checkers, int(i), world, veh, step_scalar,
                                           float(x[i]), float(y[i]), float(phi[i]),
                                           float(v[i]), float(th[i]), dt, t)
                if contact is None:
                    continue
                p = contact.pose
                oid = world.worlds[int(i)].names.index(contact.obstacle)
                gi = lane[i]
                res.contact_obstacle[gi] = oid
                res.contact_point[gi] = contact.point
                res.collision_state[gi] = state[i]
                res.collision_last[gi] = last_fired[i]
                x, y, phi = x.copy(), y.copy(), phi.copy()
                x[i], y[i], phi[i] = p.x, p.y, p.phi
                cc = clearances(x[i:i + 1], y[i:i + 1], phi[i:i + 1], veh, world.take(
                    np.array([i])))[0]
                res.min_clearance[gi] = np.minimum(res.min_clearance[gi], cc)
                one = np.zeros(n, dtype=bool)
                one[i] = True
                retire(one, COLLISION, contact.t)
                alive[i] = False
                some_dead = True
        # -- 5. advance, sensors, clearances ------------------------------------------
        if some_dead:
            x, y, phi = np.where(alive, x1, x), np.where(alive, y1, y), np.where(alive, phi1, phi)
            steer_prev = np.where(alive, th, steer_prev)
            s_meas = s_meas + np.where(alive, v * dt, 0.0)
        else:
            x, y, phi = x1, y1, phi1
            steer_prev = th
            s_meas = s_meas + v * dt
        k += 1
        t = k * dt
        if scan_period is None or t >= next_scan - 1e-9:
            ranges = scan(x, y, phi, world)
            if scan_period is not None:
                scan_index += 1
                next_scan = scan_index * scan_period
        # lower bound of the new clearance: the boxes, or the old bound less the reach
        lower = np.maximum(lower1, lower - reach, out=lower1)
        if d1_exact is not None:
            li, oi, d1 = d1_exact
            lower[oi, li] = d1
            d1a = np.where(alive[li], d1, np.inf)
            np.minimum.at(thr, (oi, li), d1a - _CLEAR_EPS)
            np.minimum.at(res.min_clearance, (lane[li], oi), d1a)
        if log is not None:
            # a pose whose lower bound is not below the minimum so far cannot lower it
            # (the pairs just computed exactly are not below it either)
            need = lower < thr
            if some_dead:
                need &= alive
            if need.any():
                oi, li = np.nonzero(need)
                if log.add(lane, li, oi, x, y, phi, lower, creach):
                    thr = np.ascontiguousarray((res.min_clearance[lane] - _CLEAR_EPS).T)
        # -- 6. end of road -----------------------------------------------------------
        out = x > world.x_end
        if out.any():
            if some_dead:
                out &= alive
            if out.any():
                retire(out, REFUSED, t)
                alive &= ~out
    if log is not None:
        log.flush()
    res.reference_checks = ref_checks
    final_metrics_lanes(res, bw, veh)
    return res


def _reference_check(
    checkers: dict[int, CollisionChecker], i: int, world: BatchWorld, veh: VehicleParams,
    step_fn: Callable[..., Pose], x: float, y: float, phi: float, v: float, th: float,
    dt: float, t0: float,
) -> Contact | None:
    """The reference's exact check of one lane's step (see the module docstring)."""
    chk = checkers.get(i)
    if chk is None:
        chk = checkers[i] = CollisionChecker(world.worlds[i], veh)
    start = Pose(x, y, phi)

    def pose_at(tau: float) -> Pose:
        return cast(Pose, step_fn(start, v, th, tau, veh))

    return chk.check_step(pose_at, dt, t0, chk.clearance(start))
