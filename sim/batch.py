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
5. odometer, laser scans at the scanner rate (hold in between; each lane at its
   own scan phase), clearances;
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

Scan timing
-----------
Each lane has its own scan phase (``run_batch(scan_phase=...)``) and scans as
:meth:`sim.sensors.SensorSuite.update` decides: at the first step whose time
``t = k dt`` satisfies ``t >= phase + j / scan_rate_hz - 1e-9`` for its next
scan ``j`` (at most one scan per step), with the same float operations; before
its first scan a lane holds ``NO_RETURN`` (NaN) ranges. Lanes whose scans fall
on different steps are scanned separately (see :class:`sim.batch_sensors.LaneSensors`).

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
each lane's values are pre-drawn in blocks from its own generator and read
at the lane's own position (lanes with different scan phases draw their
laser values at different steps), a noisy lane sees exactly the numbers the
reference run with the same seed sees. Not
supported in the batch (use :func:`sim.loop.run`): faults, odometer slip
noise (``slip_sigma > 0``) and controller rates other than every step.

Modules
-------
This module is the public face of the batch loop; every name below is
importable from here. The stages live in sibling modules:
:mod:`sim.batch_world` (:class:`BatchWorld`, the packed worlds),
:mod:`sim.batch_sensors` (ray casting, noise streams, the sensor stage),
:mod:`sim.batch_geometry` (footprint boxes and exact distances),
:mod:`sim.batch_collision` (tiers 1 and 2, the reference check),
:mod:`sim.batch_clearance` (the deferred minimum clearances),
:mod:`sim.batch_result` (controller protocol, :class:`BatchResult`) and
:mod:`sim.batch_step` (the running lanes and the stages of a step).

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
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from baliza.sim.batch_geometry import (
    box_distance,
    box_lower_bounds,
    clearances,
    footprint_boxes,
    footprint_corners,
    footprint_rects,
    pair_distances,
    rect_distance,
)
from baliza.sim.batch_result import (
    COLLISION,
    CONTROLLER_ERROR,
    KIND_NAMES,
    PARKED,
    REFUSED,
    TIMEOUT,
    BatchCommand,
    BatchController,
    BatchResult,
    BoolArray,
    FloatArray,
    IntArray,
    empty_result,
    final_metrics_lanes,
)
from baliza.sim.batch_sensors import beam_geometry, beam_ranges_lanes, cast_rays_lanes
from baliza.sim.batch_step import BatchLoop
from baliza.sim.batch_world import BatchWorld
from baliza.sim.sensors import SensorConfig
from baliza.sim.vehicle import VehicleParams
from baliza.sim.world import World

# isort: split
# The private helpers of the batch modules, re-exported: they were importable from
# here before the module was split (tests patch ``_ClearanceLog.LIMIT``).
from baliza.sim.batch_clearance import _CLEAR_EPS as _CLEAR_EPS
from baliza.sim.batch_clearance import _ClearanceLog as _ClearanceLog
from baliza.sim.batch_collision import _BAND as _BAND
from baliza.sim.batch_collision import _TOL as _TOL
from baliza.sim.batch_collision import _reference_check as _reference_check
from baliza.sim.batch_geometry import _corners_cs as _corners_cs
from baliza.sim.batch_geometry import _one_way as _one_way
from baliza.sim.batch_geometry import _one_way_rows as _one_way_rows
from baliza.sim.batch_sensors import _Presampled as _Presampled
from baliza.sim.batch_world import _FAR as _FAR
from baliza.sim.batch_world import _rect_of as _rect_of
from baliza.sim.batch_world import _rects_of as _rects_of

__all__ = [
    "COLLISION", "CONTROLLER_ERROR", "KIND_NAMES", "PARKED", "REFUSED", "TIMEOUT",
    "BatchCommand", "BatchController", "BatchResult", "BatchWorld", "BoolArray", "FloatArray",
    "IntArray", "beam_geometry", "beam_ranges_lanes", "box_distance", "box_lower_bounds",
    "cast_rays_lanes", "clearances", "empty_result", "final_metrics_lanes", "footprint_boxes",
    "footprint_corners", "footprint_rects", "pair_distances", "rect_distance", "run_batch",
]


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
    scan_phase: float | ArrayLike | None = None,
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
    scan_phase : float or array_like, optional
        Time of the first laser scan [s], scalar or per lane, each in
        ``[0, 1 / scan_rate_hz)`` (:attr:`sim.sensors.LidarModel.scan_phase`);
        default ``sensors.lidar.scan_phase`` for every lane. Lane ``i`` scans as
        ``sim.loop.run`` with ``LidarModel(scan_phase=scan_phase[i])`` does (see
        *Scan timing* in the module docstring).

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
    phases = _scan_phases(cfg, scan_phase, n_all)
    res = empty_result(n_all, bw.poly.shape[1])
    if n_all == 0:
        return res
    return BatchLoop(controller, bw, veh, cfg, dt, tmax, noise, seeds, integrator,
                     track_clearance, res, phases).run()


def _scan_phases(cfg: SensorConfig, scan_phase: float | ArrayLike | None,
                 n: int) -> FloatArray:
    """The scan phase [s] of every lane, checked as :class:`sim.sensors.LidarModel` checks
    its ``scan_phase``: 0, or in ``(0, 1 / scan_rate_hz)``."""
    if scan_phase is None:
        return np.full(n, float(cfg.lidar.scan_phase))
    phases = np.array(np.broadcast_to(np.asarray(scan_phase, dtype=float), (n,)))
    rate = cfg.lidar.scan_rate_hz
    period = 0.0 if rate is None else 1.0 / rate
    ok = (phases == 0.0) | ((phases > 0.0) & (phases < period))
    if not ok.all():
        bad = float(phases[~ok][0])
        raise ValueError(f"scan_phase must be in [0, 1 / scan_rate_hz), got {bad!r}")
    return phases
