"""Deferred exact minimum clearances of the batch lanes.

See *Minimum clearances* in :mod:`sim.batch`: poses whose clearance lower
bound is below the minimum so far are logged and resolved in bulk by
:class:`_ClearanceLog`. Lengths in [mm].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from baliza.sim.batch_geometry import pair_distances
from baliza.sim.batch_world import BatchWorld
from baliza.sim.vehicle import VehicleParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: a pose whose clearance bound is within this [mm] of the minimum so far is not evaluated
_CLEAR_EPS = 1e-9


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
