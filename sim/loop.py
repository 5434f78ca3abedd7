"""The closed loop: sensors -> controller -> actuators -> kinematics -> collision.

One run (:func:`run`) advances the world in fixed simulator steps ``dt``. The
controller runs at ``controller_rate_hz`` (default: every step); its command
is held between its ticks. Per step, in order:

1. if a controller tick is due at ``t``: read the sensors, call
   ``controller.step(readings, t)``; an exception or a non-finite command
   ends the run as ``controller_error``; ``controller.finished`` ends it as
   ``parked``;
2. if ``t >= t_max``: ``timeout``;
3. apply the actuator limits, move for ``dt`` (exact arc by default);
4. check the swept region of the step against every obstacle
   (:mod:`sim.collision`, no tunnelling): a hit ends the run as
   ``collision`` at the bisected contact time;
5. update the sensors (laser scans at 10 Hz, odometer) and the clearances;
6. if the rear-axle reference passed ``world.x_end``: ``refused``.

A wall-clock ``deadline`` (a :func:`time.perf_counter` value) stops a run that is
still going when it passes, checked before every step: the outcome is
``stopped`` -- not a verdict on the controller (neither a ``timeout``, which is
the *simulated* time limit ``t_max``, nor anything else); callers with a time
budget (``baliza search --time``) report it as "stopped by time".
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from baliza.sim.collision import CollisionChecker
from baliza.sim.faults import FaultInjector, FaultSet
from baliza.sim.metrics import FinalMetrics, final_metrics
from baliza.sim.protocol import READING_KEYS, Controller
from baliza.sim.sensors import SensorConfig, SensorSuite
from baliza.sim.trace import Trace, TraceRecorder
from baliza.sim.vehicle import Pose, VehicleParams, limit_command, step_arc, step_euler
from baliza.sim.world import World

OutcomeKind = Literal["parked", "collision", "refused", "timeout", "controller_error",
                      "stopped"]
#: Outcome kinds; ``stopped`` (the wall-clock ``deadline`` of :func:`run` passed) is
#: last, so the codes of :data:`sim.batch_result.KIND_NAMES` index into it unchanged.
OUTCOME_KINDS: tuple[str, ...] = ("parked", "collision", "refused", "timeout", "controller_error",
                                  "stopped")

Acceptance = Callable[[FinalMetrics], Mapping[str, bool]]


@dataclass(frozen=True)
class Collision:
    """Where, when and in which controller state the vehicle hit something.

    Attributes
    ----------
    obstacle : str
        Name of the obstacle.
    point : tuple of float
        A point of the contact region [mm].
    t : float
        Contact time [s].
    pose : Pose
        Pose at contact.
    state : str
        Controller state at contact.
    last_transition : str or None
        The most recent transition fired before the contact.
    """

    obstacle: str
    point: tuple[float, float]
    t: float
    pose: Pose
    state: str
    last_transition: str | None


@dataclass(frozen=True)
class AcceptanceResult:
    """Verdict of the acceptance criteria.

    Attributes
    ----------
    passed : bool
        ``outcome == "parked"`` and every criterion holds.
    criteria : dict of str to bool
        Individual criteria (empty when no acceptance function was given).
    """

    passed: bool
    criteria: dict[str, bool] = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    """Result of one closed-loop run.

    Attributes
    ----------
    kind : str
        One of :data:`OUTCOME_KINDS`.
    time_s : float
        Simulated time at the end [s].
    final_pose : Pose
        Pose at the end (at the contact for a collision).
    metrics : FinalMetrics
        Final-pose metrics.
    acceptance : AcceptanceResult
    states : tuple of str
        Distinct controller states in the order visited (repeats collapsed).
    state : str
        Controller state at the end.
    last_transition : str or None
        The most recent transition fired.
    collision : Collision or None
        Set for ``collision``.
    error : str or None
        Set for ``controller_error``: exception type and message.
    seed : int or None
        The seed of the run.
    trace : Trace or None
        Per-step trace (``record=True``).
    """

    kind: str
    time_s: float
    final_pose: Pose
    metrics: FinalMetrics
    acceptance: AcceptanceResult
    states: tuple[str, ...]
    state: str
    last_transition: str | None
    collision: Collision | None = None
    error: str | None = None
    seed: int | None = None
    trace: Trace | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (NaN and infinities become ``None``).

        Keys: ``outcome, time_s, seed, state, last_transition, states,
        collision, error, final, final_pose, min_clearance_mm,
        maneuver_time_s, acceptance``.
        """
        m = self.metrics
        col = None
        if self.collision is not None:
            c = self.collision
            col = {
                "obstacle": c.obstacle,
                "point_mm": [_num(c.point[0]), _num(c.point[1])],
                "time_s": _num(c.t),
                "state": c.state,
                "last_transition": c.last_transition,
            }
        return {
            "outcome": self.kind,
            "time_s": _num(self.time_s),
            "seed": self.seed,
            "state": self.state,
            "last_transition": self.last_transition,
            "states": list(self.states),
            "collision": col,
            "error": self.error,
            "final": {
                "heading_deg": _num(math.degrees(m.heading_error)),
                "lateral_mm": _num(m.lateral_offset),
                "gap_front_mm": _num(m.gap_front),
                "gap_rear_mm": _num(m.gap_rear),
                "centring_mm": _num(m.centring_error),
            },
            "final_pose": {
                "x_mm": _num(self.final_pose.x),
                "y_mm": _num(self.final_pose.y),
                "heading_deg": _num(math.degrees(self.final_pose.phi)),
            },
            "min_clearance_mm": {k: _num(v) for k, v in m.min_clearance.items()},
            "maneuver_time_s": _num(m.maneuver_time_s),
            "acceptance": {
                "passed": self.acceptance.passed,
                "criteria": dict(self.acceptance.criteria),
            },
        }


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


_CTRL_FAILED = object()


def run(
    controller: Controller,
    world: World,
    *,
    vehicle: VehicleParams | None = None,
    dt: float = 0.02,
    t_max: float = 120.0,
    noise: bool = True,
    seed: int | None = 0,
    faults: FaultSet | str | Iterable[str] | None = None,
    controller_rate_hz: float | None = None,
    acceptance: Acceptance | None = None,
    record: bool = True,
    sensors: SensorConfig | None = None,
    integrator: Literal["arc", "euler"] = "arc",
    deadline: float | None = None,
) -> Outcome:
    """Drive ``controller`` in ``world`` until it finishes, fails or time runs out.

    Parameters
    ----------
    controller : Controller
        Anything implementing :class:`sim.protocol.Controller`; it is
        ``reset()`` first.
    world : World
        Obstacles, start pose, end of road.
    vehicle : VehicleParams, optional
        Moving vehicle; default ``world.vehicle``.
    dt : float
        Simulator step [s].
    t_max : float
        Time limit [s] (``timeout`` beyond).
    noise : bool
        Sensor noise on (Gaussian laser and compass noise, odometer slip).
        Quantisation and the 10 Hz scan hold apply either way.
    seed : int or None
        Seed of the single ``numpy.random.Generator`` behind all randomness
        (noise and fault spikes).
    faults : FaultSet, str or iterable of str, optional
        Faults to inject (see :mod:`sim.faults` for the spec syntax).
    controller_rate_hz : float, optional
        Controller tick rate [Hz]; default every simulator step. At most one
        tick per step.
    acceptance : callable, optional
        ``FinalMetrics -> {criterion: bool}``; see
        :func:`sim.metrics.paper_acceptance`.
    record : bool
        Keep the per-step :class:`Trace`.
    sensors : SensorConfig, optional
        Sensor models; default datasheet values.
    integrator : {"arc", "euler"}
        Exact arc (default) or the paper's Euler step (Eq. 4).
    deadline : float, optional
        Wall-clock deadline, a :func:`time.perf_counter` value: a run still going
        when it passes ends ``stopped`` (checked before every step; see the
        module docstring). ``None``: no wall-clock limit.

    Returns
    -------
    Outcome

    Raises
    ------
    ValueError
        For bad run parameters (``dt``, ``t_max``, rates, fault specs).
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    if not (t_max >= 0 and math.isfinite(t_max)):
        raise ValueError(f"t_max must be finite and >= 0, got {t_max!r}")
    if controller_rate_hz is not None and not (controller_rate_hz > 0):
        raise ValueError(f"controller_rate_hz must be > 0, got {controller_rate_hz!r}")
    if integrator not in ("arc", "euler"):
        raise ValueError(f"integrator must be 'arc' or 'euler', got {integrator!r}")
    if deadline is not None and math.isnan(deadline):
        raise ValueError("deadline must be a time.perf_counter() value, got nan")
    veh = vehicle if vehicle is not None else world.vehicle
    cfg = sensors if sensors is not None else SensorConfig()
    fault_set = faults if isinstance(faults, FaultSet) else FaultSet.parse(faults)
    loop = _Run(controller, world, veh, cfg, fault_set, dt=dt, t_max=t_max, noise=noise,
                seed=seed, controller_rate_hz=controller_rate_hz, record=record,
                integrator=integrator, deadline=deadline)
    loop.start()
    loop.drive()
    return loop.outcome(acceptance, seed)


class _Run:
    """The state of one :func:`run` (arguments as there), advanced stage by stage.

    :meth:`start` resets the controller and checks the start pose;
    :meth:`drive` runs the steps (:meth:`tick`: sensors and controller;
    :meth:`move`: limits, kinematics, collision, sensor update, end of road)
    until :attr:`kind` is set; :meth:`outcome` builds the :class:`Outcome`.
    """

    def __init__(self, controller: Controller, world: World, veh: VehicleParams,
                 cfg: SensorConfig, fault_set: FaultSet, *, dt: float, t_max: float,
                 noise: bool, seed: int | None, controller_rate_hz: float | None,
                 record: bool, integrator: Literal["arc", "euler"],
                 deadline: float | None = None) -> None:
        self.controller = controller
        self.deadline = deadline
        self.world = world
        self.veh = veh
        self.dt = dt
        rng = np.random.default_rng(seed)
        injector = (
            FaultInjector(fault_set, rng, cfg.lidar.range_min, cfg.lidar.range_max)
            if fault_set
            else None
        )
        self.suite = SensorSuite(world, veh, cfg, rng if noise else None, injector)
        self.checker = CollisionChecker(world, veh)
        self.step_fn = step_arc if integrator == "arc" else step_euler
        self.period = dt if controller_rate_hz is None else 1.0 / controller_rate_hz
        self.n_steps = int(math.floor(t_max / dt + 1e-9))
        self.recorder = TraceRecorder(cfg.beams) if record else None
        # -- what the outcome reports ------------------------------------------
        self.pose = world.start
        self.kind: str | None = None
        self.error: str | None = None
        self.collision: Collision | None = None
        self.states: list[str] = []
        self.state = "?"
        self.last_fired: str | None = None
        self.first_change_t = math.nan
        # -- held between steps and controller ticks ---------------------------
        self.clear = np.zeros(0)  # clearances at the current pose [mm]
        self.cmd_speed = self.cmd_steer = 0.0
        self.steer_prev = 0.0  # wheels straight at the start
        self.readings_row: tuple[float, ...] = tuple(math.nan for _ in READING_KEYS)
        self.tick_index = 0
        self.next_tick = 0.0
        self.k = 0
        self.t = 0.0

    def note_state(self, s: str, t: float) -> None:
        """Append state ``s`` entered at ``t`` [s] to the visited states (repeats collapsed)."""
        states = self.states
        if not states or states[-1] != s:
            if states and math.isnan(self.first_change_t):
                self.first_change_t = t
            states.append(s)

    def start(self) -> None:
        """Reset the controller, sense at the start pose; a start in contact is a collision."""
        try:
            self.controller.reset()
            self.state = str(self.controller.state)
            self.note_state(self.state, 0.0)
        except Exception as exc:  # noqa: BLE001 - any controller failure is an outcome
            self.kind, self.error = "controller_error", f"reset: {type(exc).__name__}: {exc}"
        pose, checker = self.pose, self.checker
        self.suite.update(pose, 0.0, 0.0)
        self.clear = checker.observe(pose)
        if self.kind is None:
            start_hits = [i for i, c in enumerate(self.clear) if c <= 0.0]
            if start_hits:
                i = start_hits[0]
                self.kind = "collision"
                self.collision = Collision(
                    checker.names[i], _contact_point(checker, pose, i), 0.0, pose, self.state,
                    None
                )

    def drive(self) -> None:
        """Step until the run has ended (:attr:`kind` set) or the deadline has passed."""
        deadline = self.deadline
        while self.kind is None:
            if deadline is not None and time.perf_counter() >= deadline:
                self.kind = "stopped"
                break
            self.t = t = self.k * self.dt
            tick = False
            transition: str | None = None
            if t >= self.next_tick - 1e-9:
                tick = True
                ended, transition = self.tick(t)
                if ended:
                    break
            if self.k >= self.n_steps:
                self.kind = "timeout"
                break
            if self.move(t, tick, transition):
                break

    def record(self, t: float, u_speed: float, u_steer: float, tick: bool,
               transition: str | None) -> None:
        """Add the trace row of the step from ``t`` [s] (with ``record=True``)."""
        if self.recorder is not None:
            pose = self.pose
            self.recorder.add((t, pose.x, pose.y, pose.phi, self.cmd_speed, self.cmd_steer,
                               u_speed, u_steer),
                              self.readings_row, tuple(self.suite.true), tick, self.state,
                              transition)

    def tick(self, t: float) -> tuple[bool, str | None]:
        """A controller tick at ``t`` [s]: read the sensors, step the controller.

        Returns whether the run ended (``controller_error`` or ``parked``) and
        the transition fired (``None`` for none).
        """
        self.tick_index += 1
        self.next_tick = self.tick_index * self.period
        readings = self.suite.read(t)
        self.readings_row = tuple(readings.get(key, math.nan) for key in READING_KEYS)
        controller = self.controller
        transition: str | None = None
        try:
            command = controller.step(readings, t)
            self.cmd_speed = float(command.speed)
            self.cmd_steer = float(command.steer)
            self.state = str(controller.state)
            lt = controller.last_transition
            transition = None if lt is None else str(lt)
            finished = bool(controller.finished)
        except Exception as exc:  # noqa: BLE001 - any controller failure is an outcome
            self.kind, self.error = "controller_error", f"{type(exc).__name__}: {exc}"
            return True, transition
        if transition is not None:
            self.last_fired = transition
        self.note_state(self.state, t)
        cmd_speed, cmd_steer = self.cmd_speed, self.cmd_steer
        if not (math.isfinite(cmd_speed) and math.isfinite(cmd_steer)):
            self.kind = "controller_error"
            self.error = f"non-finite command (speed={cmd_speed!r}, steer={cmd_steer!r})"
            return True, transition
        if finished:
            self.kind = "parked"
            self.record(t, 0.0, 0.0, True, transition)
            return True, transition
        return False, transition

    def move(self, t: float, tick: bool, transition: str | None) -> bool:
        """Limits, motion and collision check of the step from ``t`` [s], then the sensors.

        Returns whether the run ended (``collision`` or ``refused``).
        """
        veh, checker = self.veh, self.checker
        u = limit_command(self.cmd_speed, self.cmd_steer, veh, self.dt, self.steer_prev)
        self.record(t, u.speed, u.steer, tick, transition)
        pose = self.pose
        new_pose = self.step_fn(pose, u.speed, u.steer, self.dt, veh)
        contact = checker.check_step(
            _pose_along(self.step_fn, pose, u.speed, u.steer, veh), self.dt, t, self.clear
        )
        if contact is not None:
            self.pose = contact.pose
            self.t = contact.t
            checker.observe(self.pose)
            self.kind = "collision"
            self.collision = Collision(
                contact.obstacle, contact.point, contact.t, contact.pose, self.state,
                self.last_fired
            )
            return True
        self.pose = new_pose
        self.steer_prev = u.steer
        self.k += 1
        self.t = self.k * self.dt
        self.suite.update(new_pose, self.t, u.speed * self.dt)
        self.clear = checker.observe(new_pose)
        if new_pose.x > self.world.x_end:
            self.kind = "refused"
            return True
        return False

    def outcome(self, acceptance: Acceptance | None, seed: int | None) -> Outcome:
        """The :class:`Outcome` of the ended run."""
        kind, t, pose, checker = self.kind, self.t, self.pose, self.checker
        assert kind is not None
        min_clear = {n: float(c) for n, c in zip(checker.names, checker.min_clearance,
                                                 strict=True)}
        first_change_t = self.first_change_t
        maneuver = t - first_change_t if math.isfinite(first_change_t) else math.nan
        metrics = final_metrics(
            kind, pose, self.world, self.veh, time_s=t, maneuver_time_s=maneuver,
            min_clearance=min_clear
        )
        if acceptance is not None:
            criteria = {str(k_): bool(v) for k_, v in acceptance(metrics).items()}
            verdict = AcceptanceResult(kind == "parked" and all(criteria.values()), criteria)
        else:
            verdict = AcceptanceResult(kind == "parked", {})
        return Outcome(
            kind=kind,
            time_s=t,
            final_pose=pose,
            metrics=metrics,
            acceptance=verdict,
            states=tuple(self.states),
            state=self.state,
            last_transition=self.last_fired,
            collision=self.collision,
            error=self.error,
            seed=seed,
            trace=self.recorder.freeze() if self.recorder is not None else None,
        )


def _pose_along(
    step_fn: Callable[[Pose, float, float, float, VehicleParams], Pose],
    start: Pose,
    speed: float,
    steer: float,
    veh: VehicleParams,
) -> Callable[[float], Pose]:
    """``tau -> pose`` along the motion of one step from ``start``."""

    def at(tau: float) -> Pose:
        return step_fn(start, speed, steer, tau, veh)

    return at


def _contact_point(checker: CollisionChecker, pose: Pose, i: int) -> tuple[float, float]:
    region = checker.vehicle.footprint(pose).intersection(checker.polygons[i])
    pt = region.representative_point()
    return (float(pt.x), float(pt.y))
