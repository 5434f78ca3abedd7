"""The reference engine on the ``paper`` table: the five steps of section 4, tick by tick.

Numbers are hand-computed from Table 2 (W = 260, L = 480, l = 335, b = 65 mm,
theta_max = 30 deg) and section 5 (d_min = 0.15 W = 39, s = 0.1 L = 48 mm):

* R_min = 335 / tan(30 deg) = 580.237 mm
* p_min = sqrt(2 R_min W + (L - b)^2) = sqrt(301723.2 + 172225) = 688.439 mm (Eq. 1)
* the step-1/2 threshold d_min + W = 299 mm
* d = SR1 - W/2; R = ((W + d)^2 + p^2) / (4 (W + d)) (Eq. 5):
  d = 70, p = 800 -> R = 748900 / 1320 = 567.348 < R_min (refused);
  d = 70, p = 900 -> R = 918900 / 1320 = 696.136 (accepted),
  steer = -atan(335 / 696.136) = -0.448517 rad, asin(900 / (2 R)) = 0.702890 rad.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from baliza.fsm import ControllerError, StepResult, TableController
from baliza.rules import Table, load

R_MIN = 580.2370205
P_MIN = 688.4389956
THRESHOLD = 299.0  # d_min + W
NAN = float("nan")

QUIET = {"SF1": 100.0, "SF2": 200.0, "SF3": 4000.0, "SR1": 100.0, "SR2": 200.0,
         "SR3": 900.0, "heading": 0.0, "odometer": 0.0}


def reading(**changes: float) -> dict[str, float]:
    r = dict(QUIET)
    r.update(changes)
    return r


@pytest.fixture
def ctl(paper: Table) -> TableController:
    return TableController(paper)


def drive(ctl: TableController, *ticks: dict[str, float]) -> list[StepResult]:
    return [ctl.step(r, t=0.1 * i) for i, r in enumerate(ticks)]


def to_plan(ctl: TableController, p: float, sr1: float, heading: float = 0.0) -> StepResult:
    """Steps 1 and 2: a gap of length ``p`` measured by odometry, then stop at I."""
    drive(ctl,
          reading(SF1=1500.0, odometer=100.0),        # S1.gap-start, x_gap = 100
          reading(SF1=1500.0, odometer=100.0 + p / 2),
          reading(SF1=120.0, odometer=100.0 + p),     # S1.gap-found, p latched
          reading(SR1=4000.0, odometer=150.0 + p))    # SR1 still sees the gap
    return ctl.step(reading(SR1=sr1, heading=heading, odometer=200.0 + p))


def test_constants_of_table_2_and_eq_1(paper: Table) -> None:
    c = paper.constants
    assert c["R_min"] == pytest.approx(R_MIN, abs=1e-6)
    assert c["p_min"] == pytest.approx(P_MIN, abs=1e-6)
    assert c["d_min"] + c["W"] == pytest.approx(THRESHOLD)
    assert c["s"] == pytest.approx(48.0)
    assert c["theta_max"] == pytest.approx(math.pi / 6)


def test_step1_search_outputs_and_gap_start(ctl: TableController) -> None:
    r0 = ctl.step(reading(SF1=299.0, odometer=10.0))  # not above d_min + W
    assert (r0.state, r0.transition, r0.speed, r0.steer) == ("SEARCH", None, 100.0, 0.0)
    r1 = ctl.step(reading(SF1=299.5, odometer=40.0))
    assert (r1.source, r1.state, r1.transition) == ("SEARCH", "MEASURE", "S1.gap-start")
    assert r1.registers["x_gap"] == 40.0
    assert (r1.speed, r1.steer) == (100.0, 0.0)


@pytest.mark.parametrize(("length", "expected", "state"), [
    (600.0, "S1.gap-short", "SEARCH"),
    (688.0, "S1.gap-short", "SEARCH"),   # just below p_min = 688.44
    (689.0, "S1.gap-found", "POSITION"),
    (1500.0, "S1.gap-found", "POSITION"),
])
def test_step1_gap_measured_by_odometry_against_eq_1(
        ctl: TableController, length: float, expected: str, state: str) -> None:
    drive(ctl, reading(SF1=2000.0, odometer=250.0), reading(SF1=2000.0, odometer=500.0))
    r = ctl.step(reading(SF1=THRESHOLD, odometer=250.0 + length))
    assert (r.source, r.transition, r.state) == ("MEASURE", expected, state)
    assert r.registers["p"] == (length if state == "POSITION" else 0.0)
    assert r.registers["x_gap"] == 250.0


def test_step2_stop_latches_d_and_R_of_eq_5(ctl: TableController) -> None:
    r = to_plan(ctl, p=900.0, sr1=200.0, heading=0.02)
    assert (r.source, r.transition, r.state) == ("POSITION", "S2.stop", "PLAN")
    assert r.registers["p"] == pytest.approx(900.0)
    assert r.registers["d"] == pytest.approx(70.0)              # 200 - 260/2
    assert r.registers["R"] == pytest.approx(696.1363636)       # uses the d just set
    assert r.registers["phi0"] == pytest.approx(0.02)
    assert (r.speed, r.steer) == (0.0, 0.0)


def test_step2_keeps_driving_while_sr1_sees_the_gap(ctl: TableController) -> None:
    drive(ctl, reading(SF1=1500.0, odometer=0.0), reading(SF1=100.0, odometer=900.0))
    assert ctl.state == "POSITION"
    for sr1 in (4000.0, 300.0, NAN):
        r = ctl.step(reading(SR1=sr1, odometer=950.0))
        assert (r.state, r.transition, r.speed) == ("POSITION", None, 100.0)


def test_step3_refuses_when_R_below_R_min(ctl: TableController) -> None:
    r = to_plan(ctl, p=800.0, sr1=200.0)
    assert r.registers["R"] == pytest.approx(567.3484848)
    r = ctl.step(reading())
    assert (r.source, r.transition, r.state) == ("PLAN", "S3.refuse", "SEARCH")
    assert (r.speed, r.steer) == (100.0, 0.0)


def test_steps_3_to_5_complete_maneuver(ctl: TableController) -> None:
    to_plan(ctl, p=900.0, sr1=200.0, heading=0.02)
    r = ctl.step(reading(heading=0.02))
    assert (r.transition, r.state) == ("S3.go", "ARC1")
    assert r.speed == -50.0
    assert r.steer == pytest.approx(-0.4485171848)               # -atan(l / R)
    assert abs(r.steer) <= math.pi / 6

    # step 3 ends when heading - phi0 >= asin(p / 2R) = 0.702890
    r = ctl.step(reading(heading=0.02 + 0.7028))
    assert (r.state, r.transition) == ("ARC1", None)
    r = ctl.step(reading(heading=0.02 + 0.7030))
    assert (r.transition, r.state) == ("S3.at-M", "ARC2")
    assert r.speed == -50.0
    assert r.steer == pytest.approx(0.4485171848)                # mirror arc

    # step 4 ends when SR3 <= s = 48 mm
    r = ctl.step(reading(SR3=48.5, heading=0.3))
    assert (r.state, r.transition) == ("ARC2", None)
    r = ctl.step(reading(SR3=48.0, heading=0.1))
    assert (r.transition, r.state, r.speed, r.steer) == ("S4.near-rear", "CENTRE", 50.0, 0.0)

    # step 5: centred when SF3 - SR3 <= 2 * centre_tol = 10
    r = ctl.step(reading(SF3=300.0, SR3=100.0))
    assert (r.state, r.transition) == ("CENTRE", None)
    r = ctl.step(reading(SF3=150.0, SR3=140.0))
    assert (r.transition, r.state, r.speed, r.steer) == ("S5.centred", "PARKED", 0.0, 0.0)
    assert ctl.finished
    r = ctl.step(reading(SF3=4000.0, SR3=20.0))               # final: nothing fires any more
    assert (r.state, r.transition) == ("PARKED", None)
    assert [x.transition for x in ctl.trace if x.transition] == [
        "S1.gap-start", "S1.gap-found", "S2.stop", "S3.go", "S3.at-M", "S4.near-rear",
        "S5.centred"]


def test_nan_readings_never_enable_a_transition(ctl: TableController) -> None:
    r = ctl.step(reading(SF1=NAN))
    assert (r.state, r.transition) == ("SEARCH", None)
    drive(ctl, reading(SF1=1500.0), reading(SF1=NAN, odometer=5000.0))
    assert ctl.state == "MEASURE"              # NaN is no object: the gap goes on
    assert math.isnan(ctl.trace[-1].inputs["SF1"])


def test_a_negated_guard_is_not_enabled_by_a_missing_reading(tmp_path: Path) -> None:
    """``not (SF1 > 299)`` is true for NaN in IEEE arithmetic; the engine must not fire it."""
    table = _mini(tmp_path, when="not (SF1 > 299)")
    c = TableController(table)
    for bad in (NAN, 10.0, 5000.0):             # no return, below and above the range
        r = c.step({"SF1": bad})
        assert (r.state, r.transition) == ("A", None)
    assert c.step({"SF1": 20.0}).transition == "go"


@pytest.mark.parametrize("sf1", [19.9, 4000.1, 1e9, -1.0])
def test_out_of_range_readings_count_as_missing(ctl: TableController, sf1: float) -> None:
    drive(ctl, reading(SF1=1500.0, odometer=0.0))
    r = ctl.step(reading(SF1=sf1, odometer=2000.0))  # a valid low SF1 would end the gap
    assert (r.state, r.transition) == ("MEASURE", None)
    assert r.inputs["SF1"] == sf1


def test_missing_input_key_is_an_error(ctl: TableController) -> None:
    r = dict(QUIET)
    del r["SR3"]
    with pytest.raises(ValueError, match="missing input 'SR3'"):
        ctl.step(r)


def test_reset_and_trace(ctl: TableController) -> None:
    to_plan(ctl, p=900.0, sr1=200.0)
    assert len(ctl.trace) == 5
    first, last = ctl.trace[0], ctl.trace[-1]
    assert (first.tick, first.t, first.source, first.state) == (0, 0.0, "SEARCH", "MEASURE")
    assert last.tick == 4 and last.transition == "S2.stop"
    assert ctl.last_transition == "S2.stop"
    assert first.registers["p"] == 0.0 and last.registers["p"] == 900.0  # snapshots
    assert first.inputs["SF1"] == 1500.0
    ctl.reset()
    assert ctl.state == "SEARCH" and ctl.trace == [] and ctl.last_transition is None
    assert ctl.registers == {"x_gap": 0.0, "p": 0.0, "d": 0.0, "R": 0.0, "phi0": 0.0}
    assert ctl.step(reading()).tick == 0


def test_record_false_keeps_no_trace(paper: Table) -> None:
    c = TableController(paper, record=False)
    c.step(reading(SF1=1500.0))
    assert c.trace == [] and c.state == "MEASURE"


def _mini(tmp_path: Path, when: str = "SF1 > 299", sets: str = "", regs: str = "{k: 0, q: 1}",
          steer: str = "0") -> Table:
    p = tmp_path / "mini.yaml"
    set_line = f"    set: {sets}\n" if sets else ""
    p.write_text(f"""table: mini
vehicle: {{W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg}}
inputs:
  SF1: {{range: [20, 4000]}}
registers: {regs}
outputs:
  speed: {{range: [-200, 200]}}
  steer: {{range: [-1, 1]}}
states:
  A: {{initial: true, speed: 10, steer: {steer}}}
  B: {{final: true, speed: 0, steer: 0}}
transitions:
  - id: go
    from: A
    to: B
    when: {when}
{set_line}""", encoding="utf-8")
    return load(p)


def test_partial_op_in_a_guard_raises_controller_error(tmp_path: Path) -> None:
    c = TableController(_mini(tmp_path, when="1 / k > 0"))
    with pytest.raises(ControllerError) as info:
        c.step({"SF1": 100.0})
    err = info.value
    assert (err.state, err.element) == ("A", "transition go guard")
    assert "divide(1.0, 0.0) is undefined" in str(err)


def test_partial_op_in_an_assignment_changes_nothing(tmp_path: Path) -> None:
    c = TableController(_mini(tmp_path, sets="{q: 5, k: q / k}"))
    with pytest.raises(ControllerError) as info:
        c.step({"SF1": 1000.0})
    assert info.value.element == "transition go set k"
    assert c.state == "A"
    assert c.registers == {"k": 0.0, "q": 1.0}   # q := 5 was not kept


def test_partial_op_in_an_output_raises_controller_error(tmp_path: Path) -> None:
    c = TableController(_mini(tmp_path, steer="asin(1 + k + k)", regs="{k: 0.5, q: 1}"))
    with pytest.raises(ControllerError) as info:
        c.step({"SF1": 100.0})
    assert (info.value.state, info.value.element) == ("A", "state A steer")
    assert "asin(2.0) is undefined" in str(info.value)


def test_the_machine_gets_callables_only_and_no_auto_transitions(ctl: TableController) -> None:
    machine: Any = ctl._machine
    model: Any = ctl._model
    assert set(machine.events) == {"tick"}
    trs = [t for ts in machine.events["tick"].transitions.values() for t in ts]
    assert len(trs) == len(ctl.table.transitions) == 9
    for t in trs:
        assert t.conditions and t.before
        for cond in t.conditions:
            assert callable(cond.func) and not isinstance(cond.func, str)
        for cb in [*t.before, *t.after, *t.prepare]:
            assert callable(cb) and not isinstance(cb, str)
    assert machine.auto_transitions is False
    assert not hasattr(model, "to_SEARCH") and not hasattr(model, "to_PARKED")
    assert [s for s in machine.states] == [s.name for s in ctl.table.states]


def test_priority_is_file_order(tmp_path: Path) -> None:
    p = tmp_path / "prio.yaml"
    p.write_text("""table: prio
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg}
inputs: {x: {range: [0, 10]}}
registers: {count: 0}
outputs: {speed: {range: [-1, 1]}, steer: {range: [-1, 1]}}
states:
  A: {initial: true, speed: 0, steer: 0}
  B: {speed: 1, steer: 0}
  C: {final: true, speed: 0, steer: 0}
transitions:
  - {id: first, from: A, to: B, when: x > 5, set: {count: count + 1}}
  - {id: second, from: A, to: C, when: x > 1}
""", encoding="utf-8")
    c = TableController(load(p))
    r = c.step({"x": 7.0})
    assert (r.transition, r.registers["count"]) == ("first", 1.0)  # both true: the first wins
    c.reset()
    assert c.step({"x": 3.0}).transition == "second"
