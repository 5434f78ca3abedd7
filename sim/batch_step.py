"""One :func:`sim.batch.run_batch` call: the running lanes and the stages of a step.

:class:`BatchLoop` holds the arrays of the running lanes (compacted as lanes
end) and runs the step of :mod:`sim.batch` stage by stage:
:meth:`~BatchLoop.compact` (retirement of the lanes that ended),
:meth:`~BatchLoop.tick` (sensors and controller), :meth:`~BatchLoop.retire_timeouts`,
:meth:`~BatchLoop.move` (actuator limits and kinematics),
:meth:`~BatchLoop.collide` (collision check), :meth:`~BatchLoop.advance`
(odometer, scans) with :meth:`~BatchLoop.track_clearances`, and
:meth:`~BatchLoop.retire_refused` (end of road). Lengths in [mm], headings in
[rad], times in [s].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from baliza.sim.batch_clearance import _CLEAR_EPS, _ClearanceLog
from baliza.sim.batch_collision import ExactPairs, _reference_check, screen_step, start_contact
from baliza.sim.batch_geometry import box_lower_bounds, clearances
from baliza.sim.batch_result import (
    COLLISION,
    CONTROLLER_ERROR,
    PARKED,
    REFUSED,
    TIMEOUT,
    BatchController,
    BatchResult,
    final_metrics_lanes,
)
from baliza.sim.batch_sensors import LaneSensors, _Presampled
from baliza.sim.batch_world import BatchWorld
from baliza.sim.collision import CollisionChecker, Contact
from baliza.sim.sensors import SensorConfig
from baliza.sim.vehicle import VehicleParams, step_arc, step_arc_np, step_euler, step_euler_np

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class Motion:
    """One step's motion of the running lanes (arrays over lanes).

    Attributes
    ----------
    v, th : ndarray
        Speed [mm/s] and steering [rad] after the actuator limits (0 for the
        lanes that ended in this step).
    x1, y1, phi1 : ndarray
        Poses at the end of the step [mm, mm, rad].
    reach : ndarray
        Upper bound of the path length of any body point during the step [mm].
    """

    v: FloatArray
    th: FloatArray
    x1: FloatArray
    y1: FloatArray
    phi1: FloatArray
    reach: FloatArray


class BatchLoop:
    """The state of one :func:`sim.batch.run_batch` call (arguments as there).

    ``res`` is filled in place: lanes are written to it as they end. The
    per-lane arrays hold the running lanes only; ``lane`` maps them to the
    global lane ids of ``res``.
    """

    def __init__(self, controller: BatchController, bw: BatchWorld, veh: VehicleParams,
                 cfg: SensorConfig, dt: float, tmax: FloatArray, noise: bool,
                 seeds: Sequence[int | None] | None,
                 integrator: Literal["arc", "euler"], track_clearance: bool,
                 res: BatchResult, scan_phase: FloatArray | None = None) -> None:
        n_all = bw.n
        self.controller = controller
        self.bw = bw
        self.veh = veh
        self.dt = dt
        self.res = res
        self.track_clearance = track_clearance
        self.step_np = step_arc_np if integrator == "arc" else step_euler_np
        self.step_scalar = step_arc if integrator == "arc" else step_euler
        rng: _Presampled | None = None
        reads = getattr(controller, "reads", None)
        if noise:
            rng = _Presampled(list(seeds) if seeds is not None else [0] * n_all)
        phases = (np.full(n_all, float(cfg.lidar.scan_phase)) if scan_phase is None
                  else scan_phase)
        self.sensors = LaneSensors(cfg, veh, reads, rng, phases)
        self.checkers: dict[int, CollisionChecker] = {}
        self.r_max = math.hypot(max(veh.L - veh.b, veh.b), veh.W / 2)
        self.ref_checks = 0
        # -- lane arrays (compacted as lanes end) -------------------------------
        self.lane = np.arange(n_all, dtype=np.int64)
        self.x = bw.start[:, 0].copy()
        self.y = bw.start[:, 1].copy()
        self.phi = bw.start[:, 2].copy()
        self.s_meas = np.zeros(n_all)
        self.n_steps = np.floor(tmax / dt + 1e-9).astype(np.int64)
        self.steer_prev = np.full(n_all, np.nan)
        self.first_change = np.full(n_all, np.nan)
        self.last_fired = np.full(n_all, -1, dtype=np.int64)
        controller.reset(n_all)
        self.state = np.asarray(controller.states, dtype=np.int64).copy()
        self.world = bw
        self.alive = np.ones(n_all, dtype=bool)
        self.some_dead = False  # whether a lane ended in this step (else alive is all True)
        self.k = 0
        # set by start()
        self.ranges = np.zeros((0, n_all))
        self.lower = np.zeros((0, n_all))
        self.thr = np.zeros((0, n_all))
        self.creach = np.zeros(n_all)
        self.log: _ClearanceLog | None = None

    # ------------------------------------------------------------ the loop
    def run(self) -> BatchResult:
        """Step every lane until it has ended; returns the filled result."""
        self.start()
        while self.compact():
            t = self.k * self.dt
            speed, steer = self.tick(t)
            self.retire_timeouts(t)
            if self.some_dead and not self.alive.any():
                continue
            motion = self.move(speed, steer)
            lower1, exact = self.collide(motion, t)
            self.advance(motion)
            self.track_clearances(motion, lower1, exact)
            self.retire_refused()
        return self.finish()

    def start(self) -> None:
        """Initial scan, clearances and start collisions (lanes in contact end at 0)."""
        x, y, phi, veh, res = self.x, self.y, self.phi, self.veh, self.res
        self.ranges = self.sensors.first_scan(x, y, phi, self.world)
        clear = clearances(x, y, phi, veh, self.world)
        res.min_clearance[:] = clear  # the exact minima (global lanes); see _ClearanceLog
        min_clear = clear.copy()  # per running lane: an upper bound of its exact minimum so far
        # a lower bound of the current clearance per (obstacle, lane), lanes contiguous
        self.lower = np.ascontiguousarray(clear.T)
        self.creach = np.zeros(self.bw.n)  # per lane, the sum of the steps' reaches
        self.log = _ClearanceLog(self.bw, veh, res.min_clearance) if self.track_clearance \
            else None
        start_hit = np.asarray((clear <= 0.0).any(axis=1), dtype=bool)
        if start_hit.any():
            for i in np.flatnonzero(start_hit):
                hit, point = start_contact(self.world.worlds[int(i)], veh, float(x[i]),
                                           float(y[i]), float(phi[i]), clear[i])
                res.contact_obstacle[self.lane[i]] = hit
                res.contact_point[self.lane[i]] = point
                res.collision_state[self.lane[i]] = self.state[i]
            self.retire(start_hit, COLLISION, 0.0)
        self.alive = ~start_hit
        # logged when the bound is below
        self.thr = np.ascontiguousarray((min_clear - _CLEAR_EPS).T)
        self.k = 0

    def finish(self) -> BatchResult:
        """Resolve the clearance log and fill the final-pose metrics."""
        if self.log is not None:
            self.log.flush()
        self.res.reference_checks = self.ref_checks
        final_metrics_lanes(self.res, self.bw, self.veh)
        return self.res

    # ------------------------------------------------------------ retirement
    def retire(self, mask: BoolArray, kind: int, t_end: FloatArray | float) -> None:
        """Write the lanes ``mask`` to the result as ended with ``kind`` at ``t_end`` [s]."""
        res, lane = self.res, self.lane
        ids = lane[mask]
        res.kind[ids] = kind
        res.time_s[ids] = np.broadcast_to(np.asarray(t_end, dtype=float), lane.shape)[mask]
        res.x[ids] = self.x[mask]
        res.y[ids] = self.y[mask]
        res.phi[ids] = self.phi[mask]
        res.state[ids] = self.state[mask]
        res.last_fired[ids] = self.last_fired[mask]
        res.first_change_t[ids] = self.first_change[mask]

    def _end(self, mask: BoolArray, kind: int, t: float) -> None:
        """Retire the lanes ``mask`` and mark them ended in this step."""
        self.retire(mask, kind, t)
        self.alive &= ~mask
        self.some_dead = True

    def compact(self) -> bool:
        """Drop the lanes that ended; ``False`` when none is left running."""
        alive = self.alive
        if not alive.all():
            self.res.ticks[self.lane[~alive]] = self.k
            keep = np.flatnonzero(alive)
            if keep.size == 0:
                return False
            self.lane, self.x, self.y = self.lane[keep], self.x[keep], self.y[keep]
            self.phi, self.s_meas = self.phi[keep], self.s_meas[keep]
            self.n_steps, self.steer_prev = self.n_steps[keep], self.steer_prev[keep]
            self.first_change, self.last_fired = self.first_change[keep], self.last_fired[keep]
            self.state = self.state[keep]
            self.ranges, self.thr = self.ranges[:, keep], self.thr[:, keep]
            self.lower = self.lower[:, keep]
            self.creach = self.creach[keep]
            self.world = self.world.take(keep)
            self.controller.take(keep)
            self.sensors.take(keep)
            self.checkers = {}
        self.alive = np.ones(self.lane.shape[0], dtype=bool)
        self.some_dead = False
        return True

    def retire_timeouts(self, t: float) -> None:
        """Lanes at their step limit end as ``timeout``."""
        over = self.k >= self.n_steps
        if over.any():
            over &= self.alive
            if over.any():
                self._end(over, TIMEOUT, t)

    def retire_refused(self) -> None:
        """Lanes whose reference passed ``x_end`` end as ``refused``."""
        out = self.x > self.world.x_end
        if out.any():
            if self.some_dead:
                out &= self.alive
            if out.any():
                self.retire(out, REFUSED, self.k * self.dt)
                self.alive &= ~out

    # ------------------------------------------------------------ sensors and controller
    def tick(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Read the sensors and step the controller at ``t`` [s]; returns its speed and steer.

        A failed lane ends as ``controller_error``, a finished one as ``parked``.
        """
        readings = self.sensors.readings(self.ranges, self.phi, self.s_meas)
        controller = self.controller
        cmd = controller.step(readings, t)
        new_state = np.asarray(controller.states, dtype=np.int64)
        fired = np.asarray(cmd.fired, dtype=np.int64)
        np.copyto(self.last_fired, fired, where=fired >= 0)
        changed = new_state != self.state
        changed &= np.isnan(self.first_change)
        self.first_change[changed] = t
        self.state = new_state.copy()
        speed = np.asarray(cmd.speed, dtype=float)
        steer = np.asarray(cmd.steer, dtype=float)
        failed = np.isfinite(speed)
        failed &= np.isfinite(steer)
        np.logical_not(failed, out=failed)
        failed |= np.asarray(cmd.failed, dtype=bool)
        finished = np.asarray(controller.finished, dtype=bool) & ~failed
        if failed.any():
            self._end(failed, CONTROLLER_ERROR, t)
        if finished.any():
            self._end(finished, PARKED, t)
        return speed, steer

    # ------------------------------------------------------------ kinematics
    def move(self, speed: FloatArray, steer: FloatArray) -> Motion:
        """Apply the actuator limits and move every lane for one step."""
        veh, dt, alive = self.veh, self.dt, self.alive
        if self.some_dead:
            v = np.where(alive, speed, 0.0)
            th = np.where(alive, steer, 0.0)
        else:
            v, th = speed, steer
        v = np.minimum(np.maximum(v, -veh.v_max), veh.v_max)  # np.clip, without its overhead
        if veh.steer_rate_max is not None:
            dmax = veh.steer_rate_max * dt
            prev = self.steer_prev
            has_prev = ~np.isnan(prev)
            th = np.where(has_prev, np.clip(th, prev - dmax, prev + dmax), th)
        th = np.minimum(np.maximum(th, -veh.theta_max), veh.theta_max)
        x1, y1, phi1 = self.step_np(self.x, self.y, self.phi, v, th, dt, veh.l)
        reach = np.abs(phi1 - self.phi)
        reach *= self.r_max
        reach += np.abs(v) * dt
        return Motion(v, th, x1, y1, phi1, reach)

    # ------------------------------------------------------------ collision
    def collide(self, mv: Motion, t: float) -> tuple[FloatArray, ExactPairs | None]:
        """Collision check of the step from ``t`` [s]; a hit ends the lane as ``collision``.

        Returns
        -------
        lower1 : ndarray, shape (K, n)
            Box lower bounds of the clearances at the end of the step [mm].
        exact : tuple of ndarray or None
            The pairs computed exactly at the end of the step (see
            :func:`sim.batch_collision.screen_step`).
        """
        self.creach = self.creach + mv.reach
        lower1 = box_lower_bounds(mv.x1, mv.y1, mv.phi1, self.veh, self.world)
        decide, exact = screen_step(self.lower, mv.reach, self.alive if self.some_dead else None,
                                    self.x, self.y, self.phi, mv.x1, mv.y1, mv.phi1,
                                    self.veh, self.world)
        for i in decide:
            self.ref_checks += 1
            x, y, phi = self.x, self.y, self.phi
            contact = _reference_check(self.checkers, int(i), self.world, self.veh,
                                       self.step_scalar, float(x[i]), float(y[i]),
                                       float(phi[i]), float(mv.v[i]), float(mv.th[i]),
                                       self.dt, t)
            if contact is not None:
                self._hit(int(i), contact)
        return lower1, exact

    def _hit(self, i: int, contact: Contact) -> None:
        """End running lane ``i`` at ``contact`` (pose, time, clearances there)."""
        res, world, veh = self.res, self.world, self.veh
        p = contact.pose
        oid = world.worlds[i].names.index(contact.obstacle)
        gi = self.lane[i]
        res.contact_obstacle[gi] = oid
        res.contact_point[gi] = contact.point
        res.collision_state[gi] = self.state[i]
        res.collision_last[gi] = self.last_fired[i]
        x, y, phi = self.x.copy(), self.y.copy(), self.phi.copy()
        x[i], y[i], phi[i] = p.x, p.y, p.phi
        self.x, self.y, self.phi = x, y, phi
        cc = clearances(x[i:i + 1], y[i:i + 1], phi[i:i + 1], veh, world.take(
            np.array([i])))[0]
        res.min_clearance[gi] = np.minimum(res.min_clearance[gi], cc)
        one = np.zeros(self.lane.shape[0], dtype=bool)
        one[i] = True
        self.retire(one, COLLISION, contact.t)
        self.alive[i] = False
        self.some_dead = True

    # ------------------------------------------------------------ odometer, scans, clearances
    def advance(self, mv: Motion) -> None:
        """Move the lanes still running to the end of the step; odometer and scans."""
        alive = self.alive
        if self.some_dead:
            self.x = np.where(alive, mv.x1, self.x)
            self.y = np.where(alive, mv.y1, self.y)
            self.phi = np.where(alive, mv.phi1, self.phi)
            self.steer_prev = np.where(alive, mv.th, self.steer_prev)
            self.s_meas = self.s_meas + np.where(alive, mv.v * self.dt, 0.0)
        else:
            self.x, self.y, self.phi = mv.x1, mv.y1, mv.phi1
            self.steer_prev = mv.th
            self.s_meas = self.s_meas + mv.v * self.dt
        self.k += 1
        ranges = self.sensors.scan_if_due(self.k * self.dt, self.x, self.y, self.phi,
                                          self.world, self.ranges)
        if ranges is not None:
            self.ranges = ranges

    def track_clearances(self, mv: Motion, lower1: FloatArray, exact: ExactPairs | None) -> None:
        """Carry the clearance bounds to the new poses and log those that may lower a minimum.

        ``lower1`` and ``exact`` are what :meth:`collide` computed at the end
        of the step (``lower1`` is overwritten). See :class:`_ClearanceLog`.
        """
        res, alive = self.res, self.alive
        # lower bound of the new clearance: the boxes, or the old bound less the reach
        lower = np.maximum(lower1, self.lower - mv.reach, out=lower1)
        self.lower = lower
        if exact is not None:
            li, oi, d1 = exact
            lower[oi, li] = d1
            d1a = np.where(alive[li], d1, np.inf)
            np.minimum.at(self.thr, (oi, li), d1a - _CLEAR_EPS)
            np.minimum.at(res.min_clearance, (self.lane[li], oi), d1a)
        if self.log is not None:
            # a pose whose lower bound is not below the minimum so far cannot lower it
            # (the pairs just computed exactly are not below it either)
            need = lower < self.thr
            if self.some_dead:
                need &= alive
            if need.any():
                oi, li = np.nonzero(need)
                if self.log.add(self.lane, li, oi, self.x, self.y, self.phi, lower,
                                self.creach):
                    self.thr = np.ascontiguousarray(
                        (res.min_clearance[self.lane] - _CLEAR_EPS).T)
