"""Sound enclosures of the closed loop's geometry over interval poses (paper layout).

Every function takes :class:`~rules.interval.Interval` arrays (one lane per cell
or branch) and returns enclosures of what the reference simulator computes in
plain floats: the pose after one exact-arc step (:func:`sim.vehicle.step_arc`),
a laser reading (:mod:`sim.sensors`, :mod:`sim.raycast`), and whether the
body may touch an obstacle during a step (:mod:`sim.collision`).

Obstacles are axis-aligned rectangles ``(x0, x1, y0, y1)`` whose coordinates are
intervals themselves (they depend on the cell's d and p). Units: mm, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from baliza.rules import interval as iv
from baliza.rules.interval import Interval
from baliza.sim.raycast import PARALLEL

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: [mm] a contact or a beam hit is ruled out only with this much room (float noise
#: of the simulator's own geometry is far below it)
MARGIN = 1e-6


def _c(v: float) -> Interval:
    return Interval.point(v)


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle with interval coordinates [mm] (one lane per entry)."""

    x0: Interval
    x1: Interval
    y0: Interval
    y1: Interval

    def take(self, idx: NDArray[np.intp]) -> Rect:
        """The lanes ``idx``."""
        return Rect(self.x0.take(idx), self.x1.take(idx), self.y0.take(idx), self.y1.take(idx))


def _pad(a: Interval, pad: float = 1e-9) -> Interval:
    return Interval(a.lo - pad - 1e-12 * np.abs(a.lo), a.hi + pad + 1e-12 * np.abs(a.hi))


def paper_obstacles(d: Interval, p: Interval, W: float, L: float, kerb_gap: float,
                    kerb_depth: float, x_lo: Interval, x_hi: float) -> dict[str, Rect]:
    """The rectangles of :meth:`sim.world.World.paper` (no misalignment) for interval d, p.

    Mirrors its float formulas: parked centres at ``y = -(W + d)``, the rear car
    centred at ``x = -p - L/2``, the front car at ``x = L/2``, the kerb edge at
    ``-(W + d) - W/2 - kerb_gap``; each coordinate is padded by 1e-9 mm for the
    exact-zero rotation and translation of shapely.
    """
    hw, hl = _c(W / 2), _c(L / 2)
    row = -(_c(W) + d)
    cx_rear = -p - hl
    rear = Rect(_pad(cx_rear - hl), _pad(cx_rear + hl), _pad(row - hw), _pad(row + hw))
    front = Rect(_pad(hl - hl), _pad(hl + hl), _pad(row - hw), _pad(row + hw))
    kerb_y = row - hw - _c(kerb_gap)
    kerb = Rect(_pad(x_lo), _pad(_c(x_hi)), _pad(kerb_y - _c(kerb_depth)), _pad(kerb_y))
    return {"rear_car": rear, "front_car": front, "kerb": kerb}


def sinc_half(dphi: Interval) -> Interval:
    """Enclosure of the simulator's ``_sinc(dphi / 2)`` (1 - u^2/6 <= sinc(u) <= 1)."""
    u = iv.absolute(dphi)
    umax = u.hi / 2
    lo = 1.0 - umax * umax / 6.0 - 1e-15
    return Interval(np.asarray(np.nextafter(lo, -np.inf)), np.full_like(lo, 1.0 + 4e-16))


def step_arc(x: Interval, y: Interval, phi: Interval, speed: Interval, steer: Interval,
             dt: float, l: float) -> tuple[Interval, Interval, Interval, Interval]:  # noqa: E741
    """One :func:`sim.vehicle.step_arc` step under interval (limited) inputs.

    Returns ``(x, y, phi, ds)`` after the step [mm, mm, rad, mm].
    """
    ds = speed * _c(dt)
    tan_s = iv.tan(steer)
    dphi, _ = iv.divide(ds * tan_s, _c(l))
    chord = ds * sinc_half(dphi)
    half, _ = iv.divide(dphi, _c(2.0))
    mid = phi + half
    return x + chord * iv.cos(mid), y + chord * iv.sin(mid), phi + dphi, ds


def swept_box(x0: Interval, y0: Interval, p0: Interval, x1: Interval, y1: Interval,
              p1: Interval, ds: Interval, dphi_abs: FloatArray
              ) -> tuple[Interval, Interval, Interval]:
    """A box holding every pose of a step between two pose boxes.

    The rear axle moves on one arc of turn ``|dphi|``: it stays within the hull of
    its end points widened by the sagitta (at most ``|ds| |dphi|``); the heading
    moves monotonically between its end values.
    """
    sag = np.maximum(np.abs(ds.lo), np.abs(ds.hi)) * dphi_abs + 1e-9
    return (Interval(np.minimum(x0.lo, x1.lo) - sag, np.maximum(x0.hi, x1.hi) + sag),
            Interval(np.minimum(y0.lo, y1.lo) - sag, np.maximum(y0.hi, y1.hi) + sag),
            Interval(np.minimum(p0.lo, p1.lo), np.maximum(p0.hi, p1.hi)))


def body_corners(x: Interval, y: Interval, c: Interval, s: Interval, W: float, L: float,
                 b: float) -> list[tuple[Interval, Interval]]:
    """World corners of the body for a pose box (``c, s`` = cos, sin of the heading)."""
    out = []
    for px, py in ((-b, -W / 2), (L - b, -W / 2), (L - b, W / 2), (-b, W / 2)):
        out.append((x + c * _c(px) - s * _c(py), y + s * _c(px) + c * _c(py)))
    return out


@dataclass(frozen=True)
class BodyBox:
    """The heading's cosine and sine and the body's bounding box over a pose box [mm]."""

    c: Interval
    s: Interval
    x_lo: FloatArray
    x_hi: FloatArray
    y_lo: FloatArray
    y_hi: FloatArray

    def take(self, idx: IntArray) -> BodyBox:
        """The lanes ``idx``."""
        return BodyBox(self.c.take(idx), self.s.take(idx), self.x_lo[idx], self.x_hi[idx],
                       self.y_lo[idx], self.y_hi[idx])


def body_box(x: Interval, y: Interval, phi: Interval, W: float, L: float, b: float) -> BodyBox:
    """The :class:`BodyBox` of the pose boxes (once for every obstacle)."""
    c, s = iv.cos(phi), iv.sin(phi)
    corners = body_corners(x, y, c, s, W, L, b)
    return BodyBox(c, s, np.min([q[0].lo for q in corners], axis=0),
                   np.max([q[0].hi for q in corners], axis=0),
                   np.min([q[1].lo for q in corners], axis=0),
                   np.max([q[1].hi for q in corners], axis=0))


def may_touch(x: Interval, y: Interval, phi: Interval, rect: Rect, W: float, L: float,
              b: float, box: BodyBox | None = None) -> BoolArray:
    """Lanes where the body at some pose of the box may touch ``rect``.

    The separating-axis test for two rectangles, each axis decided for the whole
    box at once: the two axes of the obstacle (the body's bounding box, ``box`` when
    given, else computed) and the two axes of the body (the obstacle's corners
    projected on them, with the heading an interval; only for the lanes the first
    two axes leave open). A lane is clear when one axis separates with
    :data:`MARGIN` to spare.
    """
    bb = box if box is not None else body_box(x, y, phi, W, L, b)
    sep = (bb.x_hi < rect.x0.lo - MARGIN) | (bb.x_lo > rect.x1.hi + MARGIN)
    sep |= (bb.y_hi < rect.y0.lo - MARGIN) | (bb.y_lo > rect.y1.hi + MARGIN)
    out = np.asarray(~sep)
    idx = np.flatnonzero(out)
    if not idx.size:
        return out
    x, y, c, s, rect = x.take(idx), y.take(idx), bb.c.take(idx), bb.s.take(idx), rect.take(idx)
    pu_lo = pu_hi = pv_lo = pv_hi = None
    for cx in (rect.x0, rect.x1):
        for cy in (rect.y0, rect.y1):
            rx, ry = cx - x, cy - y
            pu = rx * c + ry * s
            pv = ry * c - rx * s
            pu_lo = pu.lo if pu_lo is None else np.minimum(pu_lo, pu.lo)
            pu_hi = pu.hi if pu_hi is None else np.maximum(pu_hi, pu.hi)
            pv_lo = pv.lo if pv_lo is None else np.minimum(pv_lo, pv.lo)
            pv_hi = pv.hi if pv_hi is None else np.maximum(pv_hi, pv.hi)
    assert pu_lo is not None and pu_hi is not None and pv_lo is not None and pv_hi is not None
    sep2 = (pu_hi < -b - MARGIN) | (pu_lo > L - b + MARGIN)
    sep2 |= (pv_hi < -W / 2 - MARGIN) | (pv_lo > W / 2 + MARGIN)
    out[idx] = ~sep2
    return out


def _edge_range(ox: Interval, oy: Interval, ux: Interval, uy: Interval, const: Interval,
                a0: Interval, a1: Interval, vertical: bool
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Bounds of the distance to one edge along an interval beam.

    A horizontal edge is ``y = const``, ``x in [a0, a1]`` (vertical: x and y swapped).
    Returns ``(t_lo, t_if, t_hi)``: where the edge may be hit, every hit distance
    lies in ``[t_lo, t_if]`` (``t_lo = inf``: certainly missed; ``t_if = inf``: no
    finite bound); ``t_hi`` is finite only where the edge is certainly hit, and
    bounds that hit's distance.
    """
    if vertical:
        ox, oy, ux, uy = oy, ox, uy, ux
    gap = const - oy                      # signed distance to the edge's line
    along_hit, _ = iv.divide(gap, uy)     # t at the line (unbounded where uy may be 0)
    xh = ox + along_hit * ux
    uy_pos = uy.lo > 0
    uy_neg = uy.hi < 0
    toward = (uy_pos & (gap.lo > 0)) | (uy_neg & (gap.hi < 0))
    away = (uy_pos & (gap.hi < 0)) | (uy_neg & (gap.lo > 0))
    decided_dir = uy_pos | uy_neg
    miss_along = decided_dir & ((xh.hi < a0.lo - MARGIN) | (xh.lo > a1.hi + MARGIN))
    # a lower bound of any hit distance: |gap| / |uy|
    abs_uy_hi = np.maximum(np.abs(uy.lo), np.abs(uy.hi))
    gap_abs_lo = np.where((gap.lo <= 0) & (gap.hi >= 0), 0.0,
                          np.minimum(np.abs(gap.lo), np.abs(gap.hi)))
    t_line = np.where(abs_uy_hi > 0, gap_abs_lo / abs_uy_hi, np.where(gap_abs_lo > 0,
                                                                      np.inf, 0.0))
    # every hit point lies on the edge: no closer than the box-to-edge distance
    dx = np.maximum(0.0, np.maximum(a0.lo - ox.hi, ox.lo - a1.hi))
    dist = np.sqrt(dx * dx + gap_abs_lo * gap_abs_lo)
    t_line = np.maximum(t_line, dist)
    t_lo = np.where(decided_dir & toward, np.maximum(along_hit.lo, t_line), t_line)
    t_lo = np.nextafter(np.maximum(t_lo, 0.0) * (1 - 1e-12), -np.inf)
    # the simulator's rays miss an edge they run along (|cross(u, e)| <= PARALLEL)
    e_len = (a1 - a0).hi
    parallel = abs_uy_hi * e_len * (1 + 1e-9) <= PARALLEL
    missed = away | miss_along | parallel
    t_lo = np.where(missed, np.inf, t_lo)
    abs_uy_lo = np.where(uy_pos, uy.lo, np.where(uy_neg, -uy.hi, 0.0))
    inside_certain = (toward & (xh.lo >= a0.hi + MARGIN) & (xh.hi <= a1.lo - MARGIN)
                      & (abs_uy_lo * (a1 - a0).lo * (1 - 1e-9) > PARALLEL))
    bounded = decided_dir & np.isfinite(along_hit.hi)
    t_if = np.where(bounded, np.maximum(along_hit.hi, 0.0) * (1 + 1e-12) + 1e-9, np.inf)
    t_if = np.where(missed, np.inf, t_if)
    t_hi = np.where(inside_certain, along_hit.hi * (1 + 1e-12) + 1e-9, np.inf)
    return np.asarray(t_lo), np.asarray(t_if), np.asarray(t_hi)


@dataclass(frozen=True)
class RangeBox:
    """Enclosure of one beam's true range [mm] as candidate intervals.

    ``cand_lo``, ``cand_hi`` have shape (lanes, edges): the range is one of the
    candidates ``[cand_lo, cand_hi]`` (``cand_lo = inf``: not a candidate);
    ``hi`` is the certain-hit bound (``inf``: possibly no return at all).
    """

    cand_lo: FloatArray
    cand_hi: FloatArray
    hi: FloatArray

    @property
    def lo(self) -> FloatArray:
        """The smallest possible range."""
        return np.asarray(self.cand_lo.min(axis=1))


def _sel(vert: BoolArray, a: Interval, b: Interval) -> Interval:
    """``a`` where ``vert`` (a column mask), else ``b``; broadcast to (lanes, edges)."""
    return Interval(np.where(vert, a.lo[:, None], b.lo[:, None]),
                    np.where(vert, a.hi[:, None], b.hi[:, None]))


@dataclass(frozen=True)
class Edges:
    """The edges of a set of rectangles as columns (one row per lane), for ray casting.

    A horizontal edge is ``y = const``, ``x in [a0, a1]``; a vertical one (``vert``)
    ``x = const``, ``y in [a0, a1]`` [mm].
    """

    const: Interval
    a0: Interval
    a1: Interval
    vert: BoolArray

    @staticmethod
    def of(rects: list[Rect]) -> Edges:
        """The four edges of every rectangle (all of shape (lanes,))."""
        consts, a0s, a1s, verts = [], [], [], []
        for r in rects:
            for const, a0, a1, vertical in ((r.y0, r.x0, r.x1, False),
                                            (r.y1, r.x0, r.x1, False),
                                            (r.x0, r.y0, r.y1, True), (r.x1, r.y0, r.y1, True)):
                consts.append(const)
                a0s.append(a0)
                a1s.append(a1)
                verts.append(vertical)

        def cols(items: list[Interval]) -> Interval:
            return Interval(np.stack([q.lo for q in items], axis=1),
                            np.stack([q.hi for q in items], axis=1))

        return Edges(cols(consts), cols(a0s), cols(a1s), np.asarray(verts)[None, :])

    def take(self, idx: IntArray) -> Edges:
        """The rows ``idx``."""
        return Edges(Interval(self.const.lo[idx], self.const.hi[idx]),
                     Interval(self.a0.lo[idx], self.a0.hi[idx]),
                     Interval(self.a1.lo[idx], self.a1.hi[idx]), self.vert)


def beam_range(ox: Interval, oy: Interval, angle: Interval, edges: Edges) -> RangeBox:
    """Enclosure of the distance from origins ``(ox, oy)`` along ``angle`` to the first
    of ``edges`` (the simulator's ray cast, whatever the beam's float rounding).

    Where the beam may pass an obstacle's corner (the reading jumps), both sides of
    the jump are candidates: the hit on the near edge, and the hit behind it. All
    edges are handled at once, as columns.
    """
    ux, uy = iv.cos(angle), iv.sin(angle)
    n = edges.const.lo.shape[0]
    ox, oy, ux, uy = (Interval(np.broadcast_to(q.lo, (n,)), np.broadcast_to(q.hi, (n,)))
                      for q in (ox, oy, ux, uy))
    vert = edges.vert
    # a vertical edge is a horizontal one with x and y swapped; infinite bounds (a beam
    # that may be parallel to an edge) are part of the arithmetic
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_lo, t_if, t_hi = _edge_range(_sel(vert, oy, ox), _sel(vert, ox, oy), _sel(vert, uy, ux),
                                       _sel(vert, ux, uy), edges.const, edges.a0, edges.a1,
                                       False)
    hi = t_hi.min(axis=1)
    if_a = np.minimum(t_if, hi[:, None])
    relevant = t_lo <= hi[:, None]   # a hit farther than a certain hit is never the first
    return RangeBox(np.where(relevant, t_lo, np.inf), np.where(relevant, if_a, np.inf), hi)


@dataclass(frozen=True)
class Reading:
    """Enclosure of a laser reading: value interval (where present) and presence flags."""

    lo: FloatArray
    hi: FloatArray
    may_nan: BoolArray
    may_val: BoolArray


def measure(r: RangeBox, range_min: float, range_max: float, err_abs: float = 0.0,
            err_rel: float = 0.0) -> tuple[IntArray, Reading]:
    """The :meth:`sim.sensors.LidarModel.measure` of every candidate range: no return
    where the true range is outside ``[range_min, range_max]``, else the range plus an
    error of at most ``max(err_abs, err_rel * range)`` [mm] (default none), rounded to
    1 mm (``np.round`` is monotone, so the rounded ends enclose every rounded range)
    and clipped to the range.

    Overlapping candidates are joined; returns ``(lane, reading)``: the lane index of
    each resulting reading (a lane appears once per disjoint candidate), so the
    caller can split a lane where its reading may jump.
    """
    lo_c, hi_c = r.cand_lo, r.cand_hi
    order = np.argsort(lo_c, axis=1)
    lo_s = np.take_along_axis(lo_c, order, axis=1)
    hi_s = np.take_along_axis(hi_c, order, axis=1)
    run_hi = np.maximum.accumulate(hi_s, axis=1)
    finite = np.isfinite(lo_s)
    new = np.ones_like(finite)
    # rounding to 1 mm can make two candidates 1 mm apart meet: join those too
    new[:, 1:] = lo_s[:, 1:] > run_hi[:, :-1] + 1.0
    new &= finite
    new[:, 0] = True
    cid = np.cumsum(new, axis=1) - 1
    n_c = np.where(finite.any(axis=1), cid.max(axis=1, where=finite, initial=0) + 1, 1)
    lanes, los, his, nans = [], [], [], []
    for j in range(int(n_c.max())):
        sel = n_c > j
        m = (cid == j) & finite
        lo = np.where(m, lo_s, np.inf).min(axis=1)[sel]
        hi = np.where(m, hi_s, -np.inf).max(axis=1)[sel]
        none = ~m.any(axis=1)[sel]
        lo = np.where(none, np.inf, lo)
        hi = np.where(none, np.inf, hi)
        # "no return at all" (no certain hit) rides with the last candidate
        last = (n_c[sel] == j + 1) & ~np.isfinite(r.hi[sel])
        lanes.append(np.flatnonzero(sel))
        los.append(lo)
        his.append(hi)
        nans.append(last | none)
    lane = np.concatenate(lanes)
    lo = np.concatenate(los)
    hi = np.concatenate(his)
    no_ret = np.concatenate(nans)
    may_nan = (lo < range_min) | (hi > range_max) | no_ret
    may_val = (lo <= range_max) & (hi >= range_min)
    if err_abs or err_rel:
        # r - max(a, k r) increases with r (k < 1): its least value is at r = lo
        e_lo = np.nextafter(np.maximum(err_abs, err_rel * lo), np.inf)
        e_hi = np.nextafter(np.maximum(err_abs, err_rel * hi), np.inf)
        lo = np.nextafter(lo - e_lo, -np.inf)
        hi = np.nextafter(hi + e_hi, np.inf)
    lo_r = np.clip(np.round(np.clip(lo, range_min, range_max)), range_min, range_max)
    hi_r = np.clip(np.round(np.clip(hi, range_min, range_max)), range_min, range_max)
    return lane, Reading(np.asarray(lo_r), np.asarray(hi_r), np.asarray(may_nan),
                         np.asarray(may_val))
