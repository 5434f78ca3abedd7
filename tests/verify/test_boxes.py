"""Register boxes (:mod:`verify.solver.boxes`): hand-computed bounds, soundness
against the reference engine on bundled and mutated tables, termination on a
counter that grows without bound, and what they decide in ``check``."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import pytest

from baliza.rules import RuleError, RuleErrors, load_text
from baliza.rules.loader import bundled_tables
from baliza.rules.model import Table
from baliza.rules.mutate import mutants
from baliza.verify.checks import check_results
from baliza.verify.results import Verdict
from baliza.verify.solver.boxes import box_props, register_boxes
from baliza.verify.solver.replay import replay

CORRECTED = Path(bundled_tables()["corrected"]).read_text()


def test_corrected_lateral_gap_is_bounded_by_the_latch_guards() -> None:
    # d1 := SF1 - W/2 under SF1 <= d_min + W = 299 (SF1 >= 20): [-110, 169];
    # d := (d1 + SR1 - W/2) / 2 under SR1 <= 299: [(-110 + 20 - 130) / 2, (169 + 299 - 130) / 2]
    boxes = register_boxes(load_text(CORRECTED, "corrected.yaml"))
    for state in ("PLAN", "ARC1", "ARC2", "CENTRE", "PARKED"):
        lo, hi = boxes[state]["d"]
        assert lo == pytest.approx(-110.0, rel=1e-7) and lo <= -110.0
        assert hi == pytest.approx(169.0, rel=1e-7) and hi >= 169.0
        lo, hi = boxes[state]["d1"]
        assert (lo, hi) == (pytest.approx(-110.0, rel=1e-7), pytest.approx(169.0, rel=1e-7))
    # S3.go: R >= R_min narrows R in ARC1 (R_min = 335 / tan(30 deg) = 580.237 mm)
    assert boxes["ARC1"]["R"][0] == pytest.approx(335 / math.tan(math.radians(30)), rel=1e-7)
    # before the first plan the registers are at their initial values or latched so far
    assert boxes["SEARCH"]["R"][0] <= 0.0


def _reading(rng: random.Random, lo: float, hi: float) -> float:
    # the ends of the range, a few small values (thresholds of the bundled tables
    # lie at 24..300 mm), or anywhere
    r = rng.random()
    if r < 0.1:
        return lo
    if r < 0.2:
        return hi
    if r < 0.6:
        return rng.uniform(lo, min(hi, lo + 400.0))
    return rng.uniform(lo, hi)


def _runs_stay_in_boxes(table: Table, seed: int, runs: int, ticks: int) -> int:
    """Replay random input sequences; every row's registers lie in the box of its
    state. Returns the number of rows checked."""
    boxes = register_boxes(table)
    rng = random.Random(seed)
    checked = 0
    for _ in range(runs):
        seq = [{i.name: _reading(rng, float(i.lo), float(i.hi)) for i in table.inputs}
               for _ in range(ticks)]
        rows, _err = replay(table, seq)
        for row in rows:
            if "error" in row:
                continue
            box = boxes.get(row["state"])
            assert box is not None, f"{row['state']} entered but has no box"
            for reg, v in row["registers"].items():
                lo, hi = box[reg]
                assert lo <= v <= hi, (row["state"], reg, v, (lo, hi), row["step"])
            checked += 1
    return checked


@pytest.mark.parametrize("name", sorted(bundled_tables()))
def test_engine_runs_stay_in_the_boxes_of_every_bundled_table(name: str) -> None:
    table = load_text(Path(bundled_tables()[name]).read_text(), f"{name}.yaml")
    assert _runs_stay_in_boxes(table, seed=1, runs=60, ticks=80) == 60 * 80


def _mutated() -> list[Any]:
    out = []
    for name in ("paper", "corrected"):
        text = Path(bundled_tables()[name]).read_text()
        for m in mutants(text, 12, seed=7):
            try:
                out.append(pytest.param(load_text(m.text, "mutant.yaml"),
                                        id=f"{name}-{m.operator}-{m.line}"))
            except (RuleError, RuleErrors):
                continue
    return out


@pytest.mark.parametrize("table", _mutated())
def test_engine_runs_stay_in_the_boxes_of_edited_tables(table: Table) -> None:
    assert _runs_stay_in_boxes(table, seed=3, runs=25, ticks=60) > 0


COUNTER = """table: counter
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg}
inputs: {x: {range: [0, 10]}}
registers: {count: 0, m: 0}
outputs: {speed: {range: [-1, 1]}, steer: {range: [-1, 1]}}
states:
  A: {initial: true, speed: 0, steer: 0}
  B: {final: true, speed: 0, steer: 0}
transitions:
  - {id: grow, from: A, to: A, when: x > 5, set: {count: count + x, m: x}}
  - {id: stop, from: A, to: B, when: count > 100}
"""


def test_a_growing_counter_is_widened_and_the_iteration_ends() -> None:
    boxes = register_boxes(load_text(COUNTER, "counter.yaml"))
    assert boxes["A"]["count"] == (0.0, math.inf)
    # m := x under x > 5: x in [5, 10], and m's initial 0
    assert boxes["A"]["m"][0] == 0.0 and boxes["A"]["m"][1] == pytest.approx(10.0)
    # count only reaches B above 100 (the guard narrows it); m is latched as in A
    assert boxes["B"]["count"] == (pytest.approx(100.0), math.inf)
    assert boxes["B"]["m"] == boxes["A"]["m"]
    ids = {p.id for p in box_props(load_text(COUNTER, "counter.yaml"))}
    assert "aux.box.B.count" in ids and "aux.box.A.m" in ids


def test_box_lemmas_decide_the_asin_of_an_edited_radius() -> None:
    # R := ((W - d)**2 + q**2) / (4 (W + d)): asin(q / 2R) is defined only because d
    # stays in [-110, 169] (the latch guards); without the boxes the bounded search
    # ran into z3's 60 s wall-clock backstop and the result was unknown
    text = CORRECTED.replace("R: ((W + d)**2 + q**2) / (4 * (W + d))",
                             "R: ((W - d)**2 + q**2) / (4 * (W + d))")
    assert text != CORRECTED
    results = check_results(load_text(text, "edited.yaml"))
    asin = [r for r in results if r.kind == "partial.asin"]
    assert asin and all(r.verdict is Verdict.PROVED for r in asin), [r.message for r in asin]
    assert not any("backstop" in r.message for r in results)


def test_latched_definedness_decides_the_asin_behind_a_zero_divisor() -> None:
    # d := (d1 + SR1 - 2 W) / 2 lets W + d reach 0, so R's division may fail (a
    # violated partial.division); where R was latched its divisor was not 0, which
    # with R >= R_min makes W + d > 0 and asin(q / 2R) defined
    text = CORRECTED.replace("d: (d1 + SR1 - W / 2) / 2", "d: (d1 + SR1 - W * 2) / 2")
    assert text != CORRECTED
    results = {r.id: r for r in check_results(load_text(text, "edited.yaml"))}
    assert results["partial.division.transition.S2.stop.set.R.1"].verdict is Verdict.VIOLATED
    for rid in ("partial.asin.transition.S3.at-M.guard.1",
                "partial.asin.transition.S4.parallel.guard.1"):
        assert results[rid].verdict is Verdict.PROVED, results[rid].message


PAPER = Path(bundled_tables()["paper"]).read_text()
#: asin(p * 2R) leaves [-1, 1] for every gap p >= p_min: step 3 can never end
NEVER_DEFINED = PAPER.replace("asin(p / (2 * R))", "asin(p * (2 * R))")


def test_a_gap_latched_under_its_guard_is_bounded_by_it() -> None:
    # set: {p: odometer - x_gap} under odometer - x_gap >= p_min: p >= p_min after
    boxes = register_boxes(load_text(PAPER, "paper.yaml"))
    p_min = math.sqrt(2 * 580.2370208 * 260 + (480 - 65) ** 2)
    assert boxes["POSITION"]["p"][0] == pytest.approx(p_min, rel=1e-7)
    assert boxes["ARC1"]["p"][0] == pytest.approx(p_min, rel=1e-7)


def test_a_guard_that_always_fails_never_fires_and_its_targets_are_never_entered() -> None:
    from baliza.verify.solver.boxes import never_fire

    assert NEVER_DEFINED != PAPER
    table = load_text(NEVER_DEFINED, "edited.yaml")
    boxes = register_boxes(table)
    assert set(boxes) == {"SEARCH", "MEASURE", "POSITION", "PLAN", "ARC1"}
    assert never_fire(table, boxes) == {"S3.at-M", "S4.near-rear", "S5.centred"}
    for name in sorted(bundled_tables()):
        t = load_text(Path(bundled_tables()[name]).read_text(), f"{name}.yaml")
        assert never_fire(t, register_boxes(t)) == set()


def test_check_proves_the_never_defined_exit_dead_and_the_arc_stuck() -> None:
    # the boxes only steer the search; z3 proves each of these (the dead guard with
    # its definedness, the states by induction with the box lemmas)
    results = {r.id: r for r in check_results(load_text(NEVER_DEFINED, "edited.yaml"))}
    dead = results["guard.dead.S3.at-M"]
    assert dead.verdict is Verdict.VIOLATED and "where it is defined" in dead.message
    assert results["liveness.stuck.ARC1"].verdict is Verdict.VIOLATED
    for state in ("ARC2", "CENTRE", "PARKED"):
        r = results[f"reach.{state}"]
        assert r.verdict is Verdict.VIOLATED and "never be entered" in r.message
    assert results["liveness.final.ARC1"].verdict is Verdict.VIOLATED


def test_an_expression_the_intervals_cannot_enclose_gives_no_information(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # never a wrong "never entered": without boxes every state is entered and
    # every register unbounded, so the bounded model checker searches everything
    from baliza.verify.solver import boxes as bx

    def broken(table: Table) -> Any:
        raise TypeError("not enclosed")

    monkeypatch.setattr(bx, "_boxes", broken)
    table = load_text(CORRECTED, "corrected.yaml")
    got = bx.register_boxes(table)
    assert set(got) == {s.name for s in table.states}
    assert all(v == (-math.inf, math.inf) for box in got.values() for v in box.values())
    assert bx.never_fire(table, got) == set()
    assert bx.box_props(table, got) == []
