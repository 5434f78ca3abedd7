"""Batch closed loop (``verify.sweep.simulate_batch``) against the reference (``simulate``).

Hypothesis draws batches of paper scenarios (d in [0.15 W, 0.40 W], p from a
bit below p_min to a bit above 2 L, seeds, noise on or off, some world
options) for the three bundled tables. Per lane the batch must visit the same
states, fire the same transitions at the same ticks, end with the same
outcome, state, last transition, acceptance verdict and collision obstacle,
and end at the same pose:

* noise-free and noisy alike (noisy lanes draw the reference's numbers);
* pose, time and metrics within ``POSE_TOL = 1e-6`` mm / s (measured: 0 or a
  few 1e-13; numpy's sinc/tan/atan differ from math's in the last bit);
* minimum clearances within ``CLEAR_TOL = 1e-6`` mm (analytic rectangle
  distance vs shapely).
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baliza.rules import load
from baliza.verify.closedloop.world import Scenario, simulate
from baliza.verify.sweep.batch import simulate_batch

W, L = 260.0, 480.0
POSE_TOL = 1e-6
CLEAR_TOL = 1e-6
TABLES = ("paper", "corrected", "paper-full-lock")
P_MIN = 688.4389956


def _assert_same(table_name: str, scenarios: list[Scenario]) -> None:
    table = load(table_name)
    batch = simulate_batch(table, scenarios)
    for i, sc in enumerate(scenarios):
        ref = simulate(table, sc)
        got = batch.outcome(i)
        where = f"{table_name} {sc.replay_command(table_name)}"
        assert ref.trace is not None
        fired_ref = [(k, tid) for k, tid in enumerate(ref.trace.transition) if tid]
        # the trace has no row for the tick that ends a run by timeout or error
        fired = [(k, tid) for k, tid in batch.fired[i] if k < len(ref.trace.t)]
        assert fired == fired_ref, where
        assert got.kind == ref.kind, where
        assert got.states == ref.states, where
        assert got.state == ref.state, where
        assert got.last_transition == ref.last_transition, where
        assert got.acceptance.passed == ref.acceptance.passed, where
        assert got.acceptance.criteria == ref.acceptance.criteria, where
        assert abs(got.time_s - ref.time_s) <= POSE_TOL, where
        for a, b in zip(got.final_pose.as_tuple(), ref.final_pose.as_tuple(), strict=True):
            assert abs(a - b) <= POSE_TOL, where
        for name in ("heading_error", "lateral_offset", "gap_front", "gap_rear",
                     "centring_error", "maneuver_time_s"):
            a, b = getattr(got.metrics, name), getattr(ref.metrics, name)
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= POSE_TOL, (where, name)
        assert got.metrics.min_clearance.keys() == ref.metrics.min_clearance.keys()
        for k, v in ref.metrics.min_clearance.items():
            assert abs(got.metrics.min_clearance[k] - v) <= CLEAR_TOL, (where, k)
        if ref.collision is not None:
            assert got.collision is not None, where
            assert got.collision.obstacle == ref.collision.obstacle, where
            assert got.collision.state == ref.collision.state, where
            assert got.collision.last_transition == ref.collision.last_transition, where
            assert got.collision.point == pytest.approx(ref.collision.point, abs=1e-6)


world_options: st.SearchStrategy[dict[str, Any]] = st.one_of(
    st.just({}),
    st.fixed_dictionaries({"kerb_gap": st.floats(20.0, 80.0)}),
    st.fixed_dictionaries({"start_lateral": st.floats(-20.0, 20.0)}),
    st.fixed_dictionaries({"rear_misalign": st.tuples(st.floats(-15.0, 15.0),
                                                      st.floats(-0.05, 0.05))}),
)


@st.composite
def scenario(draw: st.DrawFn, noise: bool) -> Scenario:
    d = draw(st.floats(0.15 * W, 0.40 * W))
    p = draw(st.floats(P_MIN - 60.0, 2 * L + 60.0))
    return Scenario(d, p, noise=noise, seed=draw(st.integers(0, 2**31)),
                    world=draw(world_options), t_max=draw(st.sampled_from([60.0, 120.0])))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TABLES), st.booleans(), st.data())
def test_batch_equals_reference(table_name: str, noise: bool, data: st.DataObject) -> None:
    scenarios = data.draw(st.lists(scenario(noise), min_size=1, max_size=3))
    _assert_same(table_name, scenarios)


@pytest.mark.parametrize(
    ("table_name", "d", "p", "kind"),
    [
        ("paper-full-lock", 65.0, 1100.0, "collision"),  # full lock hits the rear car
        ("paper", 65.0, 900.0, "parked"),
        ("corrected", 65.0, 800.0, "refused"),
    ],
)
def test_known_outcomes(table_name: str, d: float, p: float, kind: str) -> None:
    sc = Scenario(d, p)
    batch = simulate_batch(load(table_name), [sc, Scenario(d + 5.0, p, noise=False)])
    assert batch.kind(0) == kind
    _assert_same(table_name, [sc])


def test_timeout_and_faults() -> None:
    """A short time limit ends in timeout; a faulty scenario is run by the reference."""
    table = load("paper")
    short = Scenario(65.0, 900.0, t_max=5.0)
    faulty = Scenario(65.0, 900.0, faults=("SR1:dropout@10-30",))
    batch = simulate_batch(table, [short, faulty])
    assert batch.kind(0) == "timeout"
    assert 1 in batch.reference and batch.outcome(1) is batch.reference[1]
    _assert_same("paper", [short])


def test_clearance_log_flushed_mid_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """The deferred minimum clearances, flushed every few steps, still equal the reference's."""
    from baliza.sim import batch as sim_batch

    monkeypatch.setattr(sim_batch._ClearanceLog, "LIMIT", 7)
    scenarios = [Scenario(65.0, 900.0), Scenario(65.0, 1100.0),
                 Scenario(40.0, 1000.0, world={"rear_misalign": (10.0, 0.04)})]
    _assert_same("paper", scenarios)
    _assert_same("paper-full-lock", scenarios)


def test_an_input_the_sensors_do_not_provide_fails_every_lane() -> None:
    """A table declaring an input besides the beams, the compass and the odometer: the
    reference engine fails the first tick (``missing input``, a controller error), and
    so does every lane of the batch (it raised ValueError: ``baliza sweep`` exited 4)."""
    from pathlib import Path

    from baliza.rules import bundled_tables, load_text

    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    text = text.replace("\ninputs:\n", "\ninputs:\n  SX9: {range: [20, 4000], unit: mm}\n", 1)
    table = load_text(text, "extra-input.yaml")
    scenarios = [Scenario(60.0, 900.0), Scenario(80.0, 750.0, noise=True, seed=3)]
    batch = simulate_batch(table, scenarios)
    for i, sc in enumerate(scenarios):
        ref, got = simulate(table, sc), batch.outcome(i)
        assert ref.error is not None and "missing input 'SX9'" in ref.error
        assert got.kind == ref.kind == "controller_error"
        assert got.state == ref.state == "SEARCH"
        assert got.time_s == ref.time_s == 0.0
        assert got.final_pose.as_tuple() == ref.final_pose.as_tuple()
