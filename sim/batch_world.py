"""The worlds of the batch lanes packed into padded arrays (see :mod:`sim.batch`).

Every lane has its own obstacles, start pose and end of road; :class:`BatchWorld`
holds them as arrays over lanes, padded to common sizes with far-away
degenerate edges and obstacles that no ray or footprint ever meets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import NDArray

from baliza.sim.world import World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_FAR = 1e12  # padding coordinate [mm]: padded segments and obstacles are never met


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

