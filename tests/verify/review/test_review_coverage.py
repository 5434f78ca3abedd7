"""Coverage: what the probe counts on the reference engine and on the batch kernel."""

from __future__ import annotations

from baliza.fsm.engine import TableController
from baliza.rules import load
from baliza.verify.closedloop.world import Scenario, simulate
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.review.coverage import (
    GuardProbe,
    classify,
    comparison_status,
    transition_status,
)
from baliza.verify.sweep.batch import simulate_batch

FREE = {"SF1": 700.0, "SF2": 900.0, "SF3": 4000.0, "SR1": 100.0, "SR2": 150.0,
        "SR3": 900.0, "heading": 0.0, "odometer": 0.0}


def test_counts_on_hand_made_ticks() -> None:
    table = load("paper")
    c = TableController(table, record=True)
    c.step({**FREE, "SF1": 100.0})                       # SEARCH: gap-start false
    c.step(FREE)                                         # SEARCH -> MEASURE
    c.step({**FREE, "SF1": 100.0, "odometer": 300.0})    # MEASURE -> SEARCH (short)
    c.step({**FREE, "SF1": float("nan")})                # no reading: not tried
    probe = GuardProbe(table)
    probe.observe_steps("search", c.trace)
    cov = {t.id: t for t in probe.coverage.transitions}
    start = cov["S1.gap-start"]
    assert start.fired == {"search": 1} and start.tried == {"search": 2}
    assert (start.comparisons[0].true, start.comparisons[0].false) == (
        {"search": 1}, {"search": 1})
    short = cov["S1.gap-short"]
    assert short.fired == {"search": 1} and short.tried == {"search": 1}
    assert [(cc.true["search"], cc.false["search"]) for cc in short.comparisons] == [
        (1, 0), (1, 0)]
    assert cov["S1.gap-found"].tried == {}  # the higher-priority gap-short fired
    assert probe.coverage.runs == {"search": 1} and probe.coverage.ticks == {"search": 4}


def test_kernel_and_reference_count_alike() -> None:
    table = load("paper")
    sc = Scenario(65.0, 900.0)
    ref, ker = GuardProbe(table), GuardProbe(table)
    c = TableController(table, record=True)
    simulate(table, sc, record=False, controller=c)
    ref.observe_steps("x", c.trace)
    simulate_batch(table, [sc], controller=ker.kernel_controller("x"))
    for a, b in zip(ref.coverage.transitions, ker.coverage.transitions, strict=True):
        assert (a.id, a.fired, a.tried) == (b.id, b.fired, b.tried)
        for ca, cb in zip(a.comparisons, b.comparisons, strict=True):
            assert (ca.true, ca.false) == (cb.true, cb.false), ca.text
    assert ref.coverage.ticks == ker.coverage.ticks


def test_status_from_the_verifier() -> None:
    table = load("paper")
    probe = GuardProbe(table)
    cov = {t.id: t for t in probe.coverage.transitions}
    loc = Location.of(table.loc)
    results = [
        Result("guard.dead.S3.go", "guard.dead", Verdict.VIOLATED, loc, "dead"),
        Result("reach.CENTRE", "reach.state", Verdict.VIOLATED, loc, "unreachable"),
        Result("guard.fires.S2.stop", "guard.fires", Verdict.PROVED, loc, "fires"),
    ]
    go, centred, stop = cov["S3.go"], cov["S5.centred"], cov["S2.stop"]
    assert transition_status(go, results).kind == "z3"
    assert comparison_status(go, go.comparisons[0], True, results).kind == "z3"
    assert comparison_status(go, go.comparisons[0], False, results).kind == "neither"
    assert transition_status(centred, results).result == "reach.CENTRE"
    assert comparison_status(centred, centred.comparisons[0], False, results).kind == "z3"
    st = transition_status(stop, results)
    assert st.kind == "neither" and st.result == "guard.fires.S2.stop"
    counts = classify(probe.coverage, results)
    assert counts["transitions"] == 9 and counts["transitions_z3"] == 2
    assert counts["outcomes"] == 2 * sum(len(t.comparisons) for t in cov.values())
