"""Closed-loop outcomes: collision, timeout, controller_error, parked (metrics), refused."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np
import pytest

from baliza.sim import (
    Command,
    Controller,
    Pose,
    ScriptedController,
    VehicleParams,
    World,
    paper_acceptance,
    run,
)

W, L, B = 260.0, 480.0, 65.0


class Fixed:
    """Minimal protocol implementation with configurable behaviour."""

    def __init__(self, speed: float = 0.0, steer: float = 0.0, *, finished: bool = False,
                 raise_at: float | None = None) -> None:
        self.cmd = Command(speed, steer)
        self._finished = finished
        self.raise_at = raise_at
        self.ticks: list[float] = []
        self.seen: list[Mapping[str, float]] = []

    @property
    def state(self) -> str:
        return "DONE" if self._finished else "HOLD"

    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def last_transition(self) -> str | None:
        return None

    def reset(self) -> None:
        self.ticks.clear()
        self.seen.clear()

    def step(self, readings: Mapping[str, float], t: float) -> Command:
        self.ticks.append(t)
        self.seen.append(dict(readings))
        if self.raise_at is not None and t >= self.raise_at:
            raise RuntimeError("boom")
        return self.cmd


def in_gap_pose(world: World) -> Pose:
    """Reference pose that centres the body in the gap, on the parked row's centre line."""
    assert world.layout is not None
    return Pose(-world.layout.p / 2 - (L / 2 - B), world.layout.row_y, 0.0)


def test_protocol_conformance() -> None:
    assert isinstance(Fixed(), Controller)
    assert isinstance(ScriptedController([(0, 0, 0)]), Controller)


def test_scripted_straight_into_front_car(paper_world: World) -> None:
    world = paper_world.with_start(in_gap_pose(paper_world))
    out = run(ScriptedController([(0.0, 100.0, 0.0)]), world, t_max=10, noise=False)
    assert out.kind == "collision"
    assert out.collision is not None
    assert out.collision.obstacle == "front_car"
    # front bumper at -450 + 240 = -210 -> 210 mm to the front car at 100 mm/s
    assert out.collision.t == pytest.approx(2.1, abs=1e-6)
    assert out.collision.point[0] == pytest.approx(0.0, abs=1e-3)
    assert out.collision.state == "SCRIPT"
    assert out.collision.last_transition == "row1"
    assert out.metrics.gap_front == pytest.approx(0.0, abs=1e-4)
    assert out.metrics.min_clearance["front_car"] == pytest.approx(0.0, abs=1e-4)
    j = out.to_json()
    assert j["outcome"] == "collision" and j["collision"]["obstacle"] == "front_car"
    json.dumps(j, allow_nan=False)


def test_reversing_into_rear_car_with_steer(paper_world: World) -> None:
    world = paper_world.with_start(in_gap_pose(paper_world))
    out = run(ScriptedController([(0.0, -80.0, 0.05)]), world, t_max=10, noise=False)
    assert out.kind == "collision" and out.collision is not None
    assert out.collision.obstacle == "rear_car"


def test_do_nothing_times_out(paper_world: World) -> None:
    c = Fixed()
    out = run(c, paper_world, t_max=1.0, dt=0.02)
    assert out.kind == "timeout"
    assert out.time_s == pytest.approx(1.0)
    assert out.final_pose == paper_world.start
    assert len(c.ticks) == 51  # t = 0, 0.02, ..., 1.0
    assert out.trace is not None and len(out.trace) == 50
    assert out.states == ("HOLD",)
    assert math.isnan(out.metrics.maneuver_time_s)
    assert not out.acceptance.passed


def test_controller_raising_is_an_outcome(paper_world: World) -> None:
    out = run(Fixed(100.0, raise_at=0.5), paper_world, t_max=5.0)
    assert out.kind == "controller_error"
    assert out.error is not None and "RuntimeError" in out.error and "boom" in out.error
    assert out.time_s == pytest.approx(0.5)
    assert out.to_json()["error"] == out.error


def test_controller_nan_command_is_an_error(paper_world: World) -> None:
    out = run(Fixed(math.nan, 0.0), paper_world, t_max=5.0)
    assert out.kind == "controller_error"
    assert out.error is not None and "non-finite" in out.error
    out = run(Fixed(10.0, math.inf), paper_world, t_max=5.0)
    assert out.kind == "controller_error"


def test_reset_raising_is_an_outcome(paper_world: World) -> None:
    class BadReset(Fixed):
        def reset(self) -> None:
            raise ValueError("no reset")

    out = run(BadReset(), paper_world, t_max=1.0)
    assert out.kind == "controller_error"
    assert out.error is not None and "no reset" in out.error


def test_finished_controller_parks_with_hand_metrics(paper_world: World) -> None:
    world = paper_world.with_start(in_gap_pose(paper_world))
    out = run(Fixed(finished=True), world, noise=False,
              acceptance=paper_acceptance(centring_mm=1.0, lateral_mm=1.0, heading_deg=0.1))
    assert out.kind == "parked"
    m = out.metrics
    assert m.heading_error == pytest.approx(0.0)
    assert m.lateral_offset == pytest.approx(0.0)
    assert m.gap_front == pytest.approx(900 / 2 - L / 2)  # 210
    assert m.gap_rear == pytest.approx(900 / 2 - L / 2)
    assert m.centring_error == pytest.approx(0.0)
    assert m.min_clearance["front_car"] == pytest.approx(210.0)
    assert m.min_clearance["kerb"] == pytest.approx(50.0)
    assert out.acceptance.passed and all(out.acceptance.criteria.values())
    j = out.to_json()
    for key in ("outcome", "collision", "final", "acceptance", "states", "time_s"):
        assert key in j
    assert j["final"] == pytest.approx({"heading_deg": 0.0, "lateral_mm": 0.0,
                                        "gap_front_mm": 210.0, "gap_rear_mm": 210.0,
                                        "centring_mm": 0.0})
    assert j["collision"] is None


def test_parked_off_centre_and_skewed(paper_world: World) -> None:
    p = in_gap_pose(paper_world)
    world = paper_world.with_start(Pose(p.x + 30.0, p.y + 12.0, math.radians(2.0)))
    out = run(Fixed(finished=True), world, noise=False, acceptance=paper_acceptance())
    m = out.metrics
    assert math.degrees(m.heading_error) == pytest.approx(2.0)
    # body centre moves by the 175 mm lever arm: y + 12 + 175 sin(2 deg)
    assert m.lateral_offset == pytest.approx(12.0 + 175 * math.sin(math.radians(2)))
    # rotated footprint: x extent grows by (W/2) sin(phi) on both ends
    c, s = math.cos(math.radians(2)), math.sin(math.radians(2))
    xmax = p.x + 30 + (L - B) * c + W / 2 * s
    xmin = p.x + 30 - B * c - W / 2 * s
    assert m.gap_front == pytest.approx(-xmax)
    assert m.gap_rear == pytest.approx(xmin + 900)
    assert m.centring_error == pytest.approx((m.gap_front - m.gap_rear) / 2)
    assert out.acceptance.criteria["heading"]


def test_straight_search_drive_is_refused_at_end_of_road(paper_world: World) -> None:
    out = run(ScriptedController([(0.0, 200.0, 0.0)]), paper_world, t_max=60, noise=False)
    assert out.kind == "refused"
    assert out.final_pose.x > paper_world.x_end
    # passing the parked row at d: minimum clearance to both parked cars is d
    assert out.metrics.min_clearance["rear_car"] == pytest.approx(65.0)
    assert out.metrics.min_clearance["front_car"] == pytest.approx(65.0)
    # SF1 saw the rear car (195 mm), then the kerb through the gap (505 mm)
    assert out.trace is not None
    sf1 = out.trace.readings["SF1"]
    assert 195.0 in sf1 and 505.0 in sf1


def test_controller_rate(paper_world: World) -> None:
    c = Fixed()
    out = run(c, paper_world, t_max=1.0, dt=0.02, controller_rate_hz=10.0)
    assert out.kind == "timeout"
    assert c.ticks == pytest.approx([0.1 * k for k in range(11)])
    assert out.trace is not None and int(out.trace.tick.sum()) == 10


def test_seed_reproducibility(paper_world: World) -> None:
    def sf1(seed: int) -> np.ndarray:
        out = run(ScriptedController([(0.0, 150.0, 0.0)]), paper_world, t_max=3, seed=seed)
        assert out.trace is not None
        return out.trace.readings["SF1"]

    assert np.array_equal(sf1(3), sf1(3), equal_nan=True)
    assert not np.array_equal(sf1(3), sf1(4), equal_nan=True)


def test_faults_reach_the_controller(paper_world: World) -> None:
    c = Fixed(100.0)
    run(c, paper_world, t_max=2.0, noise=False, faults=["SF1:dropout@0.5-1.0", "SR3:stuck=150"])
    by_t = dict(zip(c.ticks, c.seen, strict=True))
    for t, r in by_t.items():
        assert r["SR3"] == 150.0
        if 0.5 <= t < 1.0 - 1e-9:
            assert math.isnan(r["SF1"])
        else:
            assert r["SF1"] == 195.0


def test_euler_integrator_and_steer_rate(paper_world: World) -> None:
    veh = VehicleParams(steer_rate_max=math.radians(30))  # 1 s to full lock
    out = run(ScriptedController([(0.0, 100.0, 0.52)]), paper_world, vehicle=veh, t_max=0.5,
              integrator="euler", noise=False)
    assert out.trace is not None
    # 25 steps (t = 0 .. 0.48) each add 30 deg/s * 0.02 s
    assert out.trace.steer == pytest.approx(math.radians(30) * 0.02 * np.arange(1, 26))
    assert out.trace.cmd_steer[-1] == pytest.approx(0.52)


def test_bad_run_parameters(paper_world: World) -> None:
    with pytest.raises(ValueError):
        run(Fixed(), paper_world, dt=0.0)
    with pytest.raises(ValueError):
        run(Fixed(), paper_world, faults="SF9:dropout")
    with pytest.raises(ValueError):
        run(Fixed(), paper_world, integrator="rk4")  # type: ignore[arg-type]


def test_start_overlapping_is_collision_at_zero(paper_world: World) -> None:
    world = paper_world.with_start(Pose(0.0, -300.0, 0.0))
    out = run(Fixed(), world)
    assert out.kind == "collision" and out.collision is not None
    assert out.collision.obstacle == "front_car" and out.time_s == 0.0
