"""baliza simulator: bicycle model, sensors, obstacles, collisions, closed loop, plots.

``sim`` knows no rule table: it drives any :class:`Controller` (see
:mod:`sim.protocol`) and imports nothing else of baliza (``tests/test_layering.py``).
Units everywhere: mm, s, rad; frames and mounting in ``docs/conventions.md``.

Main API (re-exported here; the names are stable):

World and vehicle
    :class:`VehicleParams`, :class:`Pose`, :func:`step_euler`, :func:`step_arc`,
    :func:`step_euler_np`, :func:`step_arc_np`, :func:`limit_command`,
    :func:`wrap_angle`; :class:`World` (``World.paper(d, p, ...)``),
    :class:`Obstacle`, :func:`load_scenario`, :func:`read_scenario` (world and
    faults: :class:`LoadedScenario`).
Sensors and faults
    :class:`SensorConfig`, :class:`LidarModel`, :class:`CompassModel`,
    :class:`OdometerModel`, :class:`SensorSuite`, :func:`true_ranges`,
    :func:`full_scan`, :data:`BEAM_ANGLES`; :class:`Fault`, :class:`FaultSet`,
    :func:`parse_fault`; the one fault vocabulary :data:`sim.faults.FAULT_KINDS`
    (``--fault``, scenario files, search spaces).
Closed loop
    :func:`run` -> :class:`Outcome` (``kind`` in :data:`OUTCOME_KINDS`; a
    wall-clock ``deadline`` ends a run ``stopped``,
    ``metrics`` a :class:`FinalMetrics`, ``to_json()``),
    :func:`paper_acceptance`, :class:`ScriptedController`,
    :func:`load_commands`; interactive keyboard driving in
    :mod:`sim.keyboard` (``KeyboardController``, ``drive_interactive``; curses,
    imported on demand).
Collision
    :class:`CollisionChecker` (``check_step``: exact to 0.05 mm, no
    tunnelling), :func:`swept_polygon` and the batch helpers in
    :mod:`sim.collision` (``footprint_polygons``, ``swept_polygons_np``,
    ``step_reach_np``, ``intersects_matrix``, ``clearance_matrix``); batch
    kinematics ``step_arc_np`` / ``step_euler_np``; batch beams
    :func:`sim.sensors.beam_ranges_np`.
Plots
    :func:`sim.plot.plot_trajectory`, :func:`sim.plot.plot_sensors` (imported
    lazily: matplotlib is only loaded when you call them).
Errors
    :class:`SimError`, :class:`ScenarioError` (:class:`ScenarioErrors`: several
    problems of one file), :class:`FaultSpecError`.
"""

from __future__ import annotations

from baliza.sim.collision import CollisionChecker, Contact, swept_polygon
from baliza.sim.errors import FaultSpecError, ScenarioError, ScenarioErrors, SimError
from baliza.sim.faults import Fault, FaultInjector, FaultSet, parse_fault
from baliza.sim.loop import OUTCOME_KINDS, AcceptanceResult, Collision, Outcome, run
from baliza.sim.manual import CommandRow, ScriptedController, load_commands
from baliza.sim.metrics import FinalMetrics, final_metrics, paper_acceptance
from baliza.sim.protocol import BEAMS, NO_RETURN, READING_KEYS, Command, Controller
from baliza.sim.scenario import (
    LoadedScenario,
    load_scenario,
    read_scenario,
    read_scenario_text,
    scenario_from_text,
)
from baliza.sim.sensors import (
    BEAM_ANGLES,
    CompassModel,
    LidarModel,
    OdometerModel,
    Scan,
    SensorConfig,
    SensorSuite,
    full_scan,
    true_ranges,
)
from baliza.sim.trace import Trace
from baliza.sim.vehicle import (
    Pose,
    VehicleParams,
    limit_command,
    step_arc,
    step_arc_np,
    step_euler,
    step_euler_np,
    wrap_angle,
)
from baliza.sim.world import FRONT_CAR, KERB, REAR_CAR, Obstacle, PaperLayout, World

__all__ = [
    "BEAMS",
    "BEAM_ANGLES",
    "FRONT_CAR",
    "KERB",
    "NO_RETURN",
    "OUTCOME_KINDS",
    "READING_KEYS",
    "REAR_CAR",
    "AcceptanceResult",
    "Collision",
    "CollisionChecker",
    "Command",
    "CommandRow",
    "CompassModel",
    "Contact",
    "Controller",
    "Fault",
    "FaultInjector",
    "FaultSet",
    "FaultSpecError",
    "FinalMetrics",
    "LidarModel",
    "LoadedScenario",
    "Obstacle",
    "OdometerModel",
    "Outcome",
    "PaperLayout",
    "Pose",
    "Scan",
    "ScenarioError",
    "ScenarioErrors",
    "ScriptedController",
    "SensorConfig",
    "SensorSuite",
    "SimError",
    "Trace",
    "VehicleParams",
    "World",
    "final_metrics",
    "full_scan",
    "limit_command",
    "load_commands",
    "load_scenario",
    "paper_acceptance",
    "parse_fault",
    "read_scenario",
    "read_scenario_text",
    "run",
    "scenario_from_text",
    "step_arc",
    "step_arc_np",
    "step_euler",
    "step_euler_np",
    "swept_polygon",
    "true_ranges",
    "wrap_angle",
]
