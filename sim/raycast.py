"""Vectorised ray casting against line segments (numpy only, no shapely per ray).

A ray is ``o + t u`` with ``t >= 0``, ``|u| = 1``; a segment is ``a + s (c - a)``
with ``s in [0, 1]``. Every ray is intersected with every segment at once,
``(N, M)`` work, which for the six beams against a few dozen obstacle edges
is a handful of microseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


#: [mm] ``|cross(u, e)|`` at or below which a ray runs along an edge and misses it. A
#: beam that is parallel to an edge up to rounding (``cos(-pi/2)`` is 6e-17, not 0)
#: would otherwise "hit" it wherever its origin lies within 1e-14 mm of the edge's
#: line, at a distance decided by float noise; with edges of at least 1 mm this
#: only drops rays within 1e-9 rad of parallel.
PARALLEL = 1e-9


@dataclass(frozen=True)
class Segments:
    """Edges of a set of polygons, as arrays.

    Attributes
    ----------
    a, c : ndarray, shape (M, 2)
        Start and end points of each edge [mm].
    owner : ndarray of int, shape (M,)
        Index of the polygon each edge belongs to.
    """

    a: FloatArray
    c: FloatArray
    owner: IntArray

    @property
    def count(self) -> int:
        """Number of edges."""
        return int(self.a.shape[0])


def polygon_segments(polygons: list[shapely.Geometry]) -> Segments:
    """Collect the boundary edges of polygons (exterior and holes).

    Parameters
    ----------
    polygons : list of shapely geometries
        Polygons (or multipolygons / linestrings) [mm].

    Returns
    -------
    Segments
        All edges with their owner index.
    """
    starts: list[FloatArray] = []
    ends: list[FloatArray] = []
    owners: list[IntArray] = []
    for i, poly in enumerate(polygons):
        boundary = shapely.boundary(poly) if poly.geom_type in ("Polygon", "MultiPolygon") else poly
        parts = shapely.get_parts(boundary)
        for part in parts:
            coords = np.asarray(shapely.get_coordinates(part), dtype=float)
            if coords.shape[0] < 2:
                continue
            starts.append(coords[:-1])
            ends.append(coords[1:])
            owners.append(np.full(coords.shape[0] - 1, i, dtype=np.intp))
    if not starts:
        empty = np.zeros((0, 2))
        return Segments(empty, empty.copy(), np.zeros(0, dtype=np.intp))
    return Segments(np.concatenate(starts), np.concatenate(ends), np.concatenate(owners))


def cast_rays(
    origins: FloatArray,
    directions: FloatArray,
    segments: Segments,
) -> tuple[FloatArray, IntArray]:
    """Distance along each ray to the first segment it hits.

    Parameters
    ----------
    origins : ndarray, shape (N, 2)
        Ray origins [mm].
    directions : ndarray, shape (N, 2)
        Unit direction vectors.
    segments : Segments
        Obstacle edges.

    Returns
    -------
    dist : ndarray, shape (N,)
        Distance [mm] to the nearest hit, ``inf`` where the ray hits nothing.
    owner : ndarray of int, shape (N,)
        Index of the polygon hit, ``-1`` where nothing is hit.
    """
    o = np.asarray(origins, dtype=float).reshape(-1, 2)
    u = np.asarray(directions, dtype=float).reshape(-1, 2)
    n = o.shape[0]
    if segments.count == 0 or n == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.intp)
    a = segments.a[None, :, :]  # (1, M, 2)
    e = (segments.c - segments.a)[None, :, :]
    ux = u[:, None, 0]
    uy = u[:, None, 1]
    wx = a[..., 0] - o[:, None, 0]  # (N, M)
    wy = a[..., 1] - o[:, None, 1]
    denom = ux * e[..., 1] - uy * e[..., 0]  # cross(u, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * e[..., 1] - wy * e[..., 0]) / denom  # cross(w, e) / cross(u, e)
        s = (wx * uy - wy * ux) / denom  # cross(w, u) / cross(u, e)
    ok = (np.abs(denom) > PARALLEL) & (t >= 0) & (s >= 0) & (s <= 1)
    t = np.where(ok, t, np.inf)
    idx = np.argmin(t, axis=1)
    dist = t[np.arange(n), idx]
    owner = np.where(np.isfinite(dist), segments.owner[idx], -1)
    return dist, owner
