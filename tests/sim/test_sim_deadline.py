"""The wall-clock deadline of :func:`sim.loop.run`: a long run stops at it, as ``stopped``."""

from __future__ import annotations

import time
from collections.abc import Mapping

import pytest

from baliza.sim import OUTCOME_KINDS, Command, World, run
from baliza.sim.batch_result import KIND_NAMES


class StandStill:
    """Never moves, never finishes: only ``t_max`` (or the deadline) ends the run."""

    state = "WAIT"
    finished = False
    last_transition = None

    def reset(self) -> None:
        pass

    def step(self, readings: Mapping[str, float], t: float) -> Command:
        return Command(0.0, 0.0)


def test_a_long_run_stops_at_the_deadline(paper_world: World) -> None:
    t0 = time.perf_counter()
    out = run(StandStill(), paper_world, t_max=3600.0, noise=False, record=False,
              deadline=t0 + 0.3)
    wall = time.perf_counter() - t0
    assert out.kind == "stopped"
    assert 0.0 < out.time_s < 3600.0          # it did not run to the simulated limit
    assert wall < 2.0                          # it honoured the wall-clock limit
    assert out.acceptance.passed is False and out.to_json()["outcome"] == "stopped"


def test_a_passed_deadline_stops_before_the_first_step(paper_world: World) -> None:
    out = run(StandStill(), paper_world, t_max=10.0, deadline=time.perf_counter() - 1.0)
    assert out.kind == "stopped" and out.time_s == 0.0


def test_no_deadline_and_a_far_deadline_change_nothing(paper_world: World) -> None:
    a = run(StandStill(), paper_world, t_max=1.0, noise=False)
    b = run(StandStill(), paper_world, t_max=1.0, noise=False,
            deadline=time.perf_counter() + 3600.0)
    assert a.kind == b.kind == "timeout" and a.time_s == b.time_s


def test_stopped_is_a_distinct_kind_after_the_batch_codes() -> None:
    assert "stopped" in OUTCOME_KINDS and "timeout" in OUTCOME_KINDS
    assert OUTCOME_KINDS[: len(KIND_NAMES)] == KIND_NAMES


def test_a_nan_deadline_is_refused(paper_world: World) -> None:
    with pytest.raises(ValueError, match="deadline"):
        run(StandStill(), paper_world, t_max=1.0, deadline=float("nan"))
