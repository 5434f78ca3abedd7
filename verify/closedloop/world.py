"""Where a rule table meets the simulator: one closed-loop run, as the table says.

The vehicle parameters come from the table's ``vehicle`` section and the
acceptance criteria from its ``acceptance`` section, so the simulator judges a
run by exactly the criteria a reviewer reads in the table.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from baliza.fsm.engine import TableController
from baliza.rules.evaluate import compile_scalar
from baliza.rules.model import METRICS, Table
from baliza.sim import FinalMetrics, Outcome, Pose, VehicleParams, World, run
from baliza.sim.sensors import LidarModel, SensorConfig


def vehicle_of(table: Table) -> VehicleParams:
    """The simulator's vehicle from the table's ``vehicle`` section [mm, rad, mm/s]."""
    c = table.constants
    kwargs: dict[str, float] = {k: c[k] for k in ("W", "L", "l", "b", "theta_max")}
    if "v_max" in c:
        kwargs["v_max"] = c["v_max"]
    return VehicleParams(**kwargs)


def table_acceptance(table: Table) -> Callable[[FinalMetrics], dict[str, bool]]:
    """The table's acceptance criteria as ``FinalMetrics -> {criterion id: passed}``.

    A criterion reading a metric that is NaN (e.g. no parked cars) fails.
    """
    constants = dict(table.constants)
    compiled = [(c.id, compile_scalar(c.expr), c.expr.names() & set(METRICS))
                for c in table.acceptance]

    def judge(m: FinalMetrics) -> dict[str, bool]:
        env: dict[str, Any] = dict(constants)
        for name in METRICS:
            env[name] = float(getattr(m, name))
        out: dict[str, bool] = {}
        for cid, fn, reads in compiled:
            if any(math.isnan(env[r]) for r in reads):
                out[cid] = False
            else:
                out[cid] = bool(fn(env))
        return out

    return judge


@dataclass(frozen=True)
class Scenario:
    """Everything that determines one closed-loop run (and its replay command).

    Attributes
    ----------
    d, p : float
        Lateral distance and gap length of the paper layout [mm].
    noise : bool
        Sensor noise on.
    seed : int
        Seed of all randomness of the run.
    faults : tuple of str
        Fault specs (see ``sim.faults``).
    world : mapping
        Extra keyword arguments of ``World.paper`` (kerb_gap, start_offset,
        rear_misalign, front_misalign, ...).
    """

    d: float
    p: float
    noise: bool = False
    seed: int = 0
    faults: tuple[str, ...] = ()
    world: Mapping[str, Any] = field(default_factory=dict)
    dt: float = 0.02
    t_max: float = 120.0
    scan_phase: float = 0.0

    def sensors(self) -> SensorConfig | None:
        """The sensor models of the run: the default ones, with the scan phase [s]."""
        if self.scan_phase == 0.0:
            return None
        return SensorConfig(lidar=LidarModel(scan_phase=self.scan_phase))

    def replay_command(self, rules: str) -> str:
        """The exact ``baliza sim`` command that replays this scenario."""
        parts = ["baliza", "sim", rules, "--d", repr(float(self.d)), "--p", repr(float(self.p)),
                 "--seed", str(self.seed)]
        if self.noise:
            parts.append("--noise")
        for f in self.faults:
            parts += ["--fault", f]
        for key, value in sorted(self.world.items()):
            if isinstance(value, (tuple, list)):
                value = ",".join(repr(float(v)) for v in value)
            else:
                value = repr(float(value))
            parts += ["--world", f"{key}={value}"]
        if self.dt != 0.02:
            parts += ["--dt", repr(self.dt)]
        if self.t_max != 120.0:
            parts += ["--t-max", repr(self.t_max)]
        if self.scan_phase != 0.0:
            parts += ["--scan-phase", repr(self.scan_phase)]
        return " ".join(shlex.quote(p) for p in parts)


#: ``--world KEY=VALUE`` options: keyword arguments of ``World.paper`` plus start-pose
#: offsets (``start_lateral`` [mm], ``start_heading`` [rad]).
WORLD_KEYS: Mapping[str, str] = {
    "kerb_gap": "float",
    "start_offset": "float",
    "rear_misalign": "pair",
    "front_misalign": "pair",
    "start_lateral": "float",
    "start_heading": "float",
}


def build_world(table: Table, sc: Scenario) -> World:
    """The paper layout of ``sc`` for the table's vehicle."""
    return paper_world(sc, vehicle_of(table))


def paper_world(sc: Scenario, vehicle: VehicleParams | None = None) -> World:
    """The paper layout of ``sc`` (``--world`` options and start offsets applied).

    ``vehicle`` defaults to the simulator's (Table 2) vehicle.
    """
    kwargs = dict(sc.world)
    lateral = float(kwargs.pop("start_lateral", 0.0))
    heading = float(kwargs.pop("start_heading", 0.0))
    world = World.paper(sc.d, sc.p, vehicle=vehicle, **kwargs)
    if lateral or heading:
        s = world.start
        world = world.with_start(Pose(s.x, s.y + lateral, s.phi + heading))
    return world


def simulate(table: Table, sc: Scenario, *, record: bool = True,
             deadline: float | None = None,
             controller: TableController | None = None) -> Outcome:
    """Run ``table`` by the reference engine in the closed loop on scenario ``sc``.

    ``deadline`` (a :func:`time.perf_counter` value) stops a run still going when it
    passes, with outcome ``stopped`` (:func:`sim.loop.run`). ``controller``: the
    engine to run (default a new ``TableController(table, record=record)``); pass
    one built with ``record=True`` to keep its per-tick steps (coverage).
    """
    world = build_world(table, sc)
    if controller is None:
        controller = TableController(table, record=record)
    return run(controller, world, vehicle=vehicle_of(table), dt=sc.dt, t_max=sc.t_max,
               noise=sc.noise, seed=sc.seed, faults=list(sc.faults) or None,
               acceptance=table_acceptance(table), record=record, deadline=deadline,
               sensors=sc.sensors())


def parse_world_options(items: Iterable[str]) -> dict[str, Any]:
    """``["kerb_gap=30", "rear_misalign=5,0.01"]`` -> keyword arguments of ``World.paper``.

    Raises
    ------
    ValueError
        For an unknown key or a malformed value (the message lists the keys).
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in WORLD_KEYS:
            raise ValueError(f"bad --world {item!r}; expected KEY=VALUE with KEY one of "
                             f"{', '.join(WORLD_KEYS)}")
        try:
            if WORLD_KEYS[key] == "pair":
                a, b = (float(v) for v in value.split(","))
                out[key] = (a, b)
            else:
                out[key] = float(value)
        except ValueError:
            raise ValueError(f"bad --world value {item!r}") from None
        vals = out[key] if isinstance(out[key], tuple) else (out[key],)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"--world {key} must be finite")
    return out
