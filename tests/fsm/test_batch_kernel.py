"""The batch kernel against the reference engine, open loop, tick by tick.

Random reading sequences (values on both sides of every threshold, NaN, out of
range) drive one :class:`fsm.batch.BatchKernel` batch and one
:class:`fsm.engine.TableController` per lane; per tick the state, the fired
transition, the outputs and the failure (``ControllerError``) must agree.
``PARTIAL`` is a table built to exercise partial operations under
short-circuits and conditionals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.fsm.batch import (
    ERROR,
    BatchKernel,
    can_fail,
    compile_failure,
    run_kernel,
    visited_states,
)
from baliza.fsm.engine import ControllerError, TableController
from baliza.rules import Table, load, load_text

PARTIAL = """\
table: partial-ops
source: test
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg, v_max: 200}
params:
  k: 2
derived:
  R_min: l / tan(theta_max)
inputs:
  a: {range: [-100, 100], unit: mm}
  c: {range: [-100, 100], unit: mm}
registers:
  r: {init: 0, unit: mm}
  q: {init: 1, unit: mm}
outputs:
  speed: {range: [-v_max, v_max], unit: mm/s}
  steer: {range: [-theta_max, theta_max], unit: rad}
states:
  S0:
    initial: true
    speed: 10
    steer: 0
  S1:
    speed: 100 / q
    steer: atan(a / 100)
  S2:
    speed: sqrt(r) if r > 0 else -1
    steer: 0
  END:
    final: true
    speed: 0
    steer: 0
transitions:
  - id: t0
    from: S0
    to: S1
    when: a > 50 or c / a > 1
    set: {q: c - a, r: q * 2}
  - id: t1
    from: S0
    to: S2
    when: a < -50 and sqrt(c) > 3
    set: {r: c}
  - id: t2
    from: S1
    to: S0
    when: asin(a / 100) > 0.5
  - id: t3
    from: S1
    to: END
    when: (1 / c if c > 0 else -1) > 0.05
  - id: t4
    from: S2
    to: S0
    when: c < 0
    set: {r: 0 - r}
  - id: t5
    from: S2
    to: END
    when: a > 0
invariants: []
acceptance: []
"""

NAN = math.nan


def _partial() -> Table:
    return load_text(PARTIAL, "partial.yaml")


def _compare(table: Table, seq: list[dict[str, list[float]]], n: int) -> None:
    kernel = BatchKernel(table)
    bs = kernel.init(n)
    refs = [TableController(table) for _ in range(n)]
    dead = [False] * n
    for tick, row in enumerate(seq):
        readings = {k: np.asarray(v, dtype=float) for k, v in row.items()}
        out = kernel.step(bs, readings)
        for i, ref in enumerate(refs):
            if dead[i]:
                assert bs.status[i] == ERROR
                continue
            before = ref.state
            try:
                r = ref.step({k: v[i] for k, v in row.items()})
            except ControllerError:
                assert out.failed[i], (tick, i, row)
                assert kernel.state_names[int(bs.state[i])] == before
                assert out.fired[i] == -1
                dead[i] = True
                continue
            assert not out.failed[i], (tick, i, kernel.elements[int(bs.error[i])])
            assert kernel.state_names[int(bs.state[i])] == r.state
            fired = None if out.fired[i] < 0 else kernel.transition_ids[int(out.fired[i])]
            assert fired == r.transition
            assert out.speed[i] == pytest.approx(r.speed, rel=1e-12, abs=1e-12)
            assert out.steer[i] == pytest.approx(r.steer, rel=1e-12, abs=1e-12)
            for reg, val in ref.registers.items():
                assert bs.registers[reg][i] == pytest.approx(val, rel=1e-12, abs=1e-12)


VALUES = st.sampled_from([-150.0, -100.0, -60.0, -10.0, -1.0, 0.0, 0.5, 1.0, 9.0, 10.0, 49.0,
                          60.0, 100.0, 150.0, NAN])


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_partial_table_matches_reference(data: st.DataObject) -> None:
    n = data.draw(st.integers(1, 5))
    ticks = data.draw(st.integers(1, 10))
    seq = [{name: data.draw(st.lists(VALUES, min_size=n, max_size=n)) for name in ("a", "c")}
           for _ in range(ticks)]
    _compare(_partial(), seq, n)


BEAM_VALUES = st.sampled_from([NAN, 10.0, 20.0, 24.0, 48.0, 100.0, 298.0, 299.0, 299.5, 300.0,
                               900.0, 4000.0, 4001.0])
HEADINGS = st.sampled_from([NAN, -1.0, -0.1, 0.0, 0.3, 0.8, 1.2, 4.0])
ODOMETER = st.sampled_from([NAN, -5.0, 0.0, 500.0, 690.0, 1000.0, 2.0e6])


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(["paper", "corrected", "paper-full-lock"]), st.data())
def test_bundled_tables_match_reference(name: str, data: st.DataObject) -> None:
    table = load(name)
    n = data.draw(st.integers(1, 4))
    ticks = data.draw(st.integers(1, 25))
    seq = []
    for _ in range(ticks):
        row = {b: data.draw(st.lists(BEAM_VALUES, min_size=n, max_size=n))
               for b in ("SF1", "SF2", "SF3", "SR1", "SR2", "SR3")}
        row["heading"] = data.draw(st.lists(HEADINGS, min_size=n, max_size=n))
        row["odometer"] = data.draw(st.lists(ODOMETER, min_size=n, max_size=n))
        seq.append(row)
    _compare(table, seq, n)


def test_scripted_maneuver_paper() -> None:
    """The five steps of section 4 in one lane, a refusal in another (hand-made readings)."""
    table = load("paper")
    free, car = 900.0, 150.0
    rows = []
    for sf1, sr1, odo in [(car, car, 0.0), (free, car, 10.0), (car, car, 910.0),
                          (car, 200.0, 950.0), (car, 200.0, 950.0)]:
        rows.append({"SF1": [sf1, sf1], "SF2": [500.0, 500.0], "SF3": [900.0, 900.0],
                     "SR1": [sr1, sr1], "SR2": [500.0, 500.0], "SR3": [900.0, 900.0],
                     "heading": [0.0, 0.0], "odometer": [odo, odo * 0.85]})
    kernel, bs, outs = run_kernel(table, [{k: np.asarray(v) for k, v in r.items()} for r in rows])
    rec = bs.record()
    assert [kernel.transition_ids[c] for _, c in rec[0]] == [
        "S1.gap-start", "S1.gap-found", "S2.stop", "S3.go"]
    assert [kernel.transition_ids[c] for _, c in rec[1]] == [
        "S1.gap-start", "S1.gap-found", "S2.stop", "S3.refuse"]
    assert visited_states(kernel, rec[0])[-1] == "ARC1"
    assert outs[-1].speed[0] == -50.0 and outs[-1].steer[0] < 0
    assert visited_states(kernel, rec[1])[-2:] == ("PLAN", "SEARCH")


def test_failure_analysis_is_static_where_it_can_be() -> None:
    table = load("paper")
    guards = {t.id: t.guard for t in table.transitions}
    assert not can_fail(guards["S1.gap-start"])
    assert can_fail(guards["S3.at-M"])
    assert compile_failure(guards["S1.gap-start"])({}) is False


def test_final_lanes_do_not_step() -> None:
    table = _partial()
    kernel = BatchKernel(table)
    bs = kernel.init(2)
    go = {"a": np.array([60.0, 0.0]), "c": np.array([70.0, 1.0])}  # lane 0: S0 -> S1
    kernel.step(bs, go)
    end = {"a": np.array([0.0, 0.0]), "c": np.array([1.0, 1.0])}  # lane 0: S1 -> END
    kernel.step(bs, end)
    assert kernel.state_names[int(bs.state[0])] == "END"
    out = kernel.step(bs, go)
    assert out.fired[0] == -1 and kernel.state_names[int(bs.state[0])] == "END"
    assert out.speed[0] == 0.0
