"""Sensors of the batch lanes: laser ranges against each lane's own world, noise, readings.

:class:`LaneSensors` is the sensor stage of :func:`sim.batch.run_batch`: the
held laser scans at the scanner rate, the compass and the odometer of every
running lane, as :class:`sim.sensors.SensorSuite` reads them (see *Numerics*
and *Noise* in :mod:`sim.batch`). Ranges in [mm], headings in [rad].
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from baliza.sim.batch_world import BatchWorld
from baliza.sim.protocol import BEAMS
from baliza.sim.raycast import PARALLEL
from baliza.sim.sensors import BEAM_ANGLES, SensorConfig, scanner_mounts
from baliza.sim.vehicle import VehicleParams, wrap_angle_np

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


# ------------------------------------------------------------------ ray casting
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
    ok = (np.abs(denom) > PARALLEL) & (t >= 0) & (s >= 0) & (s <= 1)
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
    denominator; ``|denom| > PARALLEL`` as there (rays along an edge miss it).

    Returns
    -------
    ndarray, shape (n, len(names))
        ``inf`` where the beam hits nothing.
    """
    return _beam_ranges_edges(x, y, phi, vehicle, world.edges_t, names)


def _beam_ranges_edges(x: FloatArray, y: FloatArray, phi: FloatArray, vehicle: VehicleParams,
                       edges_t: FloatArray, names: tuple[str, ...]) -> FloatArray:
    """:func:`beam_ranges_lanes` against ``edges_t`` (``BatchWorld.edges_t`` of the lanes)."""
    mx, my, ang = beam_geometry(vehicle, names)
    n = x.shape[0]
    out = np.empty((n, len(names)))
    ax, ay, ex, ey = edges_t  # (M, n) each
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
            np.greater(np.abs(den), PARALLEL, out=ok2)
            ok &= ok2
            np.less_equal(sv, 1.0, out=ok2)
            ok &= ok2
            np.where(ok, t, np.inf).min(axis=0, out=out[:, j])  # faster than t[~ok] = inf
    return out


# ------------------------------------------------------------------ noise
class _Presampled:
    """Per-lane standard normals pre-drawn from each lane's own generator.

    Duck-types the one ``Generator`` method the sensor models call,
    ``standard_normal(shape)``, returning for a shape ``(n, k)`` (or ``(n,)``)
    the next ``k`` (or 1) values of every lane's stream; :meth:`lanes` gives the
    same for a subset of the lanes (the lanes whose laser scan is due, when the
    lanes' scan phases differ). Every lane keeps its own read position in the
    buffer, so each lane consumes its own stream in its own order, exactly as the
    reference's generator would.
    """

    def __init__(self, seeds: Sequence[int | None], block: int = 512) -> None:
        self.gens = [np.random.default_rng(s) for s in seeds]
        self.block = block
        self.buf = np.empty((len(self.gens), 0))
        self.pos = np.zeros(len(self.gens), dtype=np.int64)

    def _need(self, k: int) -> None:
        """Make room for ``k`` more values of the lane furthest ahead."""
        if not self.gens:
            return
        lo, hi = int(self.pos.min()), int(self.pos.max())
        if hi + k <= self.buf.shape[1]:
            return
        kept = self.buf[:, lo:]
        self.pos = self.pos - lo
        while kept.shape[1] < hi - lo + k:
            fresh = np.stack([g.standard_normal(self.block) for g in self.gens])
            kept = np.concatenate([kept, fresh], axis=1)
        self.buf = kept

    def standard_normal(self, shape: Any = None) -> FloatArray:
        shp = (shape,) if isinstance(shape, int) else tuple(shape)
        k = 1 if len(shp) == 1 else int(np.prod(shp[1:]))
        self._need(k)
        pos = self.pos
        if pos.size == 0:
            return np.empty(shp)
        p0 = int(pos[0])
        if (pos == p0).all():  # the lanes in step: one slice
            out = self.buf[:, p0:p0 + k]
        else:
            out = self.buf[np.arange(pos.size)[:, None], pos[:, None] + np.arange(k)]
        self.pos = pos + k
        return np.asarray(out.reshape(shp), dtype=float)

    def draw(self, idx: IntArray, k: int) -> FloatArray:
        """The next ``k`` values of the lanes ``idx``, shape ``(len(idx), k)``."""
        self._need(k)
        out = self.buf[idx[:, None], self.pos[idx][:, None] + np.arange(k)]
        self.pos[idx] += k
        return np.asarray(out, dtype=float)

    def lanes(self, idx: IntArray) -> _LaneDraws:
        """A ``standard_normal(shape)`` source of the lanes ``idx`` only."""
        return _LaneDraws(self, idx)

    def take(self, idx: IntArray) -> None:
        self.gens = [self.gens[int(i)] for i in idx]
        self.buf = self.buf[idx]
        self.pos = self.pos[idx]


class _LaneDraws:
    """:meth:`_Presampled.standard_normal` for a subset of the lanes (rows in ``idx`` order)."""

    def __init__(self, src: _Presampled, idx: IntArray) -> None:
        self.src = src
        self.idx = idx

    def standard_normal(self, shape: Any = None) -> FloatArray:
        shp = (shape,) if isinstance(shape, int) else tuple(shape)
        k = 1 if len(shp) == 1 else int(np.prod(shp[1:]))
        return self.src.draw(self.idx, k).reshape(shp)


# ------------------------------------------------------------------ the sensor stage
class LaneSensors:
    """The sensor models over the running lanes: held laser scans, compass, odometer.

    Parameters
    ----------
    cfg : SensorConfig
        Sensor models, shared by all lanes.
    vehicle : VehicleParams
        The moving vehicle (scanner mounts).
    reads : collection of str, optional
        The reading names the controller ever reads; beams outside it are not
        cast (their readings are NaN, the noise draws are the same). ``None``:
        every beam is cast.
    rng : _Presampled, optional
        The lanes' noise streams; ``None`` for noise off.
    phases : ndarray, shape (n,)
        Scan phase [s] per lane (:attr:`sim.sensors.LidarModel.scan_phase`, one
        per lane; ``cfg.lidar.scan_phase`` is not read).

    Attributes
    ----------
    scan_period : float or None
        Scanner period [s]; ``None`` scans every step.
    phase, scan_index, next_scan : ndarray, shape (n,)
        Per running lane: its scan phase [s], the scans it has taken, and the
        time of its next scan [s], ``phase + scan_index * scan_period``.

    Notes
    -----
    The scan schedule is :meth:`sim.sensors.SensorSuite.update`'s, per lane: a
    lane scans at time ``t`` when ``t >= next_scan - 1e-9`` (at most once per
    step), then ``scan_index += 1`` and ``next_scan = phase + scan_index *
    period``, with the same float operations, so the batch scans at exactly the
    steps the reference does. Before a lane's first scan its held ranges are
    ``NO_RETURN`` (NaN), as the reference's. A lane that does not scan in a step
    draws no laser noise in it.
    """

    def __init__(self, cfg: SensorConfig, vehicle: VehicleParams,
                 reads: Collection[str] | None, rng: _Presampled | None,
                 phases: FloatArray) -> None:
        self.vehicle = vehicle
        self.lidar, self.compass, self.odo = cfg.lidar, cfg.compass, cfg.odometer
        self.beams = cfg.beams
        self.cast_beams = tuple(b for b in self.beams if reads is None or b in reads)
        self.cast_cols = np.array([self.beams.index(b) for b in self.cast_beams],
                                  dtype=np.int64)
        self.rng = rng
        self.meas_rng = cast(np.random.Generator, rng) if rng is not None else None
        lidar = self.lidar
        self.scan_period = None if lidar.scan_rate_hz is None else 1.0 / lidar.scan_rate_hz
        self.phase = np.array(phases, dtype=float)
        self.scan_index = np.zeros(self.phase.shape[0], dtype=np.int64)
        self.next_scan = self.phase.copy()

    def scan(self, x: FloatArray, y: FloatArray, phi: FloatArray, world: BatchWorld,
             rng: np.random.Generator | None = None,
             lanes: IntArray | None = None) -> FloatArray:
        """Readings ``(beams, n)`` [mm]; beams the controller never reads are not cast.

        ``lanes``: scan only these lanes (``x, y, phi`` are theirs, ``world`` holds all
        lanes); ``rng`` is their noise source (default every lane's).
        """
        true = np.full((x.shape[0], len(self.beams)), np.inf)
        if self.cast_beams:
            edges = world.edges_t if lanes is None else world.edges_t[:, :, lanes]
            true[:, self.cast_cols] = _beam_ranges_edges(x, y, phi, self.vehicle, edges,
                                                         self.cast_beams)
        # measured lane-major (the noise draws' order), kept beam-major (contiguous readings)
        src = rng if rng is not None else self.meas_rng
        return np.ascontiguousarray(self.lidar.measure(true, src).T)

    def first_scan(self, x: FloatArray, y: FloatArray, phi: FloatArray,
                   world: BatchWorld) -> FloatArray:
        """The held ranges at ``t = 0``: a scan for the lanes due then (phase 0), NaN
        (no scan yet) for the others."""
        held = np.full((len(self.beams), x.shape[0]), np.nan)
        ranges = self.scan_if_due(0.0, x, y, phi, world, held)
        return held if ranges is None else ranges

    def scan_if_due(self, t: float, x: FloatArray, y: FloatArray, phi: FloatArray,
                    world: BatchWorld, held: FloatArray) -> FloatArray | None:
        """The new held ranges ``(beams, n)`` if a scan is due at ``t`` [s] for some
        lane, else ``None``; ``held`` (not modified) are the ranges held so far.

        Without a scanner rate a scan is due every step.
        """
        if self.scan_period is None:
            return self.scan(x, y, phi, world)
        due = t >= self.next_scan - 1e-9
        if not due.any():
            return None
        if due.all():
            ranges = self.scan(x, y, phi, world)
        else:
            idx = np.flatnonzero(due)
            src = (cast(np.random.Generator, self.rng.lanes(idx)) if self.rng is not None
                   else None)
            ranges = held.copy()
            ranges[:, idx] = self.scan(x[idx], y[idx], phi[idx], world, src, idx)
        self.scan_index = np.where(due, self.scan_index + 1, self.scan_index)
        self.next_scan = np.where(due, self.phase + self.scan_index * self.scan_period,
                                  self.next_scan)
        return ranges

    def readings(self, ranges: FloatArray, phi: FloatArray,
                 s_meas: FloatArray) -> dict[str, FloatArray]:
        """The controller's readings: held ranges ``(beams, n)`` [mm], compass, odometer.

        The compass draws one noise value per lane (with noise on); the
        odometer counts the travelled distance ``s_meas`` [mm] in encoder ticks.
        """
        n = phi.shape[0]
        readings: dict[str, FloatArray] = dict(zip(self.beams, ranges, strict=True))
        if self.rng is not None:
            z = self.rng.standard_normal((n,))
            readings["heading"] = wrap_angle_np(phi + self.compass.sigma * z)
        else:
            readings["heading"] = wrap_angle_np(phi + 0.0)
        odo = self.odo
        if odo.tick_mm == 1.0:  # x / 1.0 and 1.0 * x are exact: the same numbers, two ops less
            readings["odometer"] = np.floor(s_meas + 1e-9)
        else:
            readings["odometer"] = (odo.tick_mm * np.floor(s_meas / odo.tick_mm + 1e-9)
                                    if odo.tick_mm > 0 else s_meas.copy())
        return readings

    def take(self, idx: IntArray) -> None:
        """Keep only the lanes ``idx`` (their noise streams and scan schedules; compaction)."""
        self.phase = self.phase[idx]
        self.scan_index = self.scan_index[idx]
        self.next_scan = self.next_scan[idx]
        if self.rng is not None:
            self.rng.take(idx)
