"""The shipped table: the specific verdicts ``baliza check paper`` establishes."""

from __future__ import annotations

from typing import Any

import pytest

from baliza.verify.results import Report, Verdict

P, V, U = Verdict.PROVED, Verdict.VIOLATED, Verdict.UNKNOWN

EXPECTED = {
    # invariants, by induction (with the proved register ranges and latched Eq. 5)
    "invariant.steer-limit": P,
    "invariant.speed-limit": P,
    "invariant.arcs-feasible": P,
    "invariant.parked-stopped": P,
    "register.range.R": P,
    "register.range.d": P,
    "register.range.p": P,
    # partial operations that need reachability facts: atan(l / R) and asin(p / (2R))
    "partial.division.state.ARC1.steer.1": P,
    "partial.division.state.ARC2.steer.1": P,
    "partial.division.transition.S3.at-M.guard.1": P,
    "partial.asin.transition.S3.at-M.guard.1": P,
    "partial.division.transition.S2.stop.set.R.1": P,
    # every state reachable on a replayed trace
    "reach.PARKED": P,
    "reach.ARC2": P,
    # guards
    "guard.overlap.PLAN.S3.go~S3.refuse": P,
    "guard.overlap.MEASURE.S1.gap-found~S1.gap-short": P,
    "guard.gap.PLAN": P,
    "guard.gap.ARC1": V,          # implicit stay while the arc is driven (info)
    "guard.fires.S3.refuse": P,
    "guard.fires.S5.centred": P,
    # PLAN waits on registers only and one of its guards always holds: no deadlock
    "liveness.deadlock.PLAN": P,
    # step 3 compares raw compass readings: stuck when phi0 is near +180 deg (the
    # one error of the table); every other state can always be left, and a final
    # state stays reachable from each in the guard graph
    "liveness.stuck.ARC1": V,
    "liveness.stuck.SEARCH": P,
    "liveness.stuck.MEASURE": P,
    "liveness.stuck.ARC2": P,
    "liveness.final.ARC1": P,
    "liveness.final.MEASURE": P,
    # declarations: SF2 and SR2 are declared but never read
    "structure.unused.input.SF2": V,
    "structure.unused.input.SR2": V,
    "structure.unused.input.SF1": P,
    "invariant.vacuity.parked-stopped": P,
}


def _by_id(report: Report) -> dict[str, Verdict]:
    return {r.id: r.verdict for r in report.results}


@pytest.mark.parametrize("rid", sorted(EXPECTED))
def test_paper_verdict(paper_report: Report, rid: str) -> None:
    got = _by_id(paper_report)
    assert rid in got, f"missing result {rid}"
    assert got[rid] is EXPECTED[rid], next(r for r in paper_report.results if r.id == rid)


def test_paper_overall(paper_report: Report) -> None:
    assert paper_report.verdict is Verdict.VIOLATED
    assert paper_report.exit_code == 1
    # exactly one error: the first arc can be stuck near +180 deg
    errors = [r.id for r in paper_report.results
              if r.verdict is Verdict.VIOLATED and r.severity == "error"]
    assert errors == ["liveness.stuck.ARC1"]
    assert not [r.id for r in paper_report.results
                if r.verdict is Verdict.UNKNOWN and r.severity == "error"]
    # a complete report: every family is present
    kinds = {r.kind.split(".")[0] for r in paper_report.results}
    assert {"structure", "reach", "register", "invariant", "guard", "partial"} <= kinds
    # no result without a location except none expected
    assert all(r.location is not None for r in paper_report.results)


def test_paper_witness_traces_replay(paper_report: Report) -> None:
    """Every reachability witness is an engine trace ending in its state."""
    from baliza.rules import load
    from baliza.verify.solver.replay import replay

    table = load("paper")
    for r in paper_report.results:
        if r.kind != "reach.state":
            continue
        assert r.witness is not None
        trace = r.witness["trace"]
        rows, err = replay(table, [row["inputs"] for row in trace])
        assert err is None
        assert rows[-1]["state"] == r.id.split(".", 1)[1]


def test_report_cached_is_same_object(report_of: Any, report_of_text: Any) -> None:
    assert report_of("paper") is report_of("paper")
