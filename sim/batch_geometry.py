"""Footprint geometry of the batch lanes: bounding boxes, corners, exact distances.

The distances are those of the collision tiers and the minimum clearances of
:func:`sim.batch.run_batch` (see *Collision check* in :mod:`sim.batch`): a
box-to-box lower bound (tier 1) and the exact footprint-to-rectangle distance
(tier 2). All lengths in [mm], headings in [rad].
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.sim.batch_world import BatchWorld
from baliza.sim.vehicle import VehicleParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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
