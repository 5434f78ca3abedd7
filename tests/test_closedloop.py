"""A table in the closed loop: vehicle and acceptance taken from the table; replay."""

from __future__ import annotations

import json
import math

import pytest

from baliza.main import main
from baliza.rules import load
from baliza.sim import FinalMetrics, Pose
from baliza.verify.closedloop.world import (
    Scenario,
    parse_world_options,
    simulate,
    table_acceptance,
    vehicle_of,
)


def test_vehicle_comes_from_the_table() -> None:
    v = vehicle_of(load("paper"))
    assert (v.W, v.L, v.l, v.b, v.v_max) == (260.0, 480.0, 335.0, 65.0, 200.0)
    assert v.theta_max == pytest.approx(math.radians(30))


def _metrics(**kw: float) -> FinalMetrics:
    base = dict(outcome="parked", pose=Pose(0.0, 0.0, 0.0), heading_error=0.0,
                lateral_offset=0.0, gap_front=100.0, gap_rear=100.0, centring_error=0.0,
                time_s=1.0, maneuver_time_s=1.0, min_clearance={})
    base.update(kw)
    return FinalMetrics(**base)  # type: ignore[arg-type]


def test_acceptance_is_the_tables_criteria() -> None:
    judge = table_acceptance(load("paper"))
    ok = judge(_metrics())
    assert ok == {"aligned": True, "in-row": True, "centred": True, "clear-front": True,
                  "clear-rear": True}
    # 2 deg is the table's limit for `aligned`; 0.1 W = 26 mm for `in-row`
    assert judge(_metrics(heading_error=math.radians(2.1)))["aligned"] is False
    assert judge(_metrics(heading_error=math.radians(1.9)))["aligned"] is True
    assert judge(_metrics(lateral_offset=-26.5))["in-row"] is False
    # a metric that could not be measured fails its criterion
    assert judge(_metrics(gap_front=math.nan))["clear-front"] is False


def test_corrected_parks_and_meets_acceptance() -> None:
    out = simulate(load("corrected"), Scenario(65.0, 900.0))
    assert out.kind == "parked"
    assert out.acceptance is not None and out.acceptance.passed
    assert out.states == ("SEARCH", "MEASURE", "POSITION", "PLAN", "ARC1", "ARC2", "CENTRE",
                          "PARKED")
    assert abs(out.metrics.heading_error) < math.radians(0.5)


def test_faithful_paper_parks_but_ends_off_parallel() -> None:
    out = simulate(load("paper"), Scenario(65.0, 900.0))
    assert out.kind == "parked"
    assert out.acceptance is not None and not out.acceptance.passed
    assert out.acceptance.criteria["aligned"] is False
    # step 4 stops at SR3 <= s before the S is complete: about 4 deg are left
    assert math.degrees(out.metrics.heading_error) == pytest.approx(4.0, abs=0.5)


def test_paper_refuses_when_R_below_R_min() -> None:
    # d = 65, p = 700: R = (325^2 + 700^2) / 1300 = 458.2 mm < R_min = 580.2 mm
    out = simulate(load("paper"), Scenario(65.0, 700.0))
    assert out.kind == "refused"
    fired = [t for t in out.trace.transition if t]
    assert fired[:4] == ["S1.gap-start", "S1.gap-found", "S2.stop", "S3.refuse"]


def test_paper_skips_a_gap_shorter_than_eq1() -> None:
    out = simulate(load("paper"), Scenario(65.0, 600.0))  # p_min = 688.4 mm
    assert out.kind == "refused"
    fired = [t for t in out.trace.transition if t]
    assert fired[:2] == ["S1.gap-start", "S1.gap-short"]


def test_replay_command_reproduces_the_run_exactly(capsys: pytest.CaptureFixture[str]) -> None:
    sc = Scenario(71.5, 912.25, noise=True, seed=7, world={"kerb_gap": 30.0,
                                                           "rear_misalign": (5.0, 0.01)})
    direct = simulate(load("corrected"), sc).to_json()
    cmd = sc.replay_command("corrected")
    assert cmd.startswith("baliza sim corrected --d 71.5 --p 912.25 --seed 7 --noise")
    assert main([*cmd.split()[1:], "--json"]) == 0
    replayed = json.loads(capsys.readouterr().out)
    assert replayed["final_pose"] == direct["final_pose"]
    assert replayed["states"] == direct["states"]
    assert replayed["replay"] == cmd


def test_world_options_are_checked() -> None:
    assert parse_world_options(["kerb_gap=30", "front_misalign=2,0.01"]) == {
        "kerb_gap": 30.0, "front_misalign": (2.0, 0.01)}
    with pytest.raises(ValueError, match="KEY one of"):
        parse_world_options(["kerbgap=3"])
    with pytest.raises(ValueError, match="bad --world value"):
        parse_world_options(["rear_misalign=3"])
    with pytest.raises(ValueError, match="finite"):
        parse_world_options(["kerb_gap=nan"])
