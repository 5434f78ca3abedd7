"""Liveness checks, each with a table that violates it and one that does not.

``liveness.deadlock`` (register-only guards, none holds), ``liveness.stuck`` (no
reading within range lets a transition fire) and ``liveness.final`` (EF final on
the guard graph). The violating tables are single edits of the shipped ones; the
witness of each violated result replays in the reference engine.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from baliza.rules import load_text
from baliza.verify.results import Report, Result, Verdict
from baliza.verify.solver.replay import replay

TABLES = Path(__file__).resolve().parents[2] / "rules" / "tables"
PAPER = (TABLES / "paper.yaml").read_text(encoding="utf-8")


def _edit(old: str, new: str, base: str = PAPER) -> str:
    assert base.count(old) == 1, old
    return base.replace(old, new)


def _result(report: Report, rid: str) -> Result:
    (r,) = [r for r in report.results if r.id == rid]
    return r


def _replays(text: str, r: Result) -> None:
    assert r.witness is not None and r.witness.get("trace")
    trace = r.witness["trace"]
    rows, err = replay(load_text(text, "<variant>"), [row["inputs"] for row in trace])
    assert err is None
    assert [(x["state"], x["transition"]) for x in rows] == \
        [(x["state"], x["transition"]) for x in trace]


#: S3.refuse deleted: PLAN (register-only guards) waits forever when R < R_min
NO_REFUSE = _edit("""  - id: S3.refuse
    from: PLAN
    to: SEARCH
    when: R < R_min
    step: "step 3: R smaller than R_min, the vehicle cannot park here; search again"
""", "")
#: S4.near-rear asks SR3 beyond the scanner's range: ARC2 can never be left
SR3_BEYOND = _edit("when: SR3 <= s\n", "when: SR3 > 100000\n")
#: S4.near-rear goes back to ARC1: ARC1 <-> ARC2 forever, PARKED never reached
LOOP = _edit("""    from: ARC2
    to: CENTRE""", """    from: ARC2
    to: ARC1""")


def test_deadlock_violated_with_a_replayed_witness(report_of_text: Any) -> None:
    r = _result(report_of_text(NO_REFUSE), "liveness.deadlock.PLAN")
    assert r.verdict is Verdict.VIOLATED and r.severity == "error"
    assert "waits forever" in r.message
    _replays(NO_REFUSE, r)


def test_deadlock_proved_on_paper(paper_report: Report) -> None:
    assert _result(paper_report, "liveness.deadlock.PLAN").verdict is Verdict.PROVED


def test_stuck_when_every_reading_is_out_of_range(report_of_text: Any) -> None:
    report = report_of_text(SR3_BEYOND)
    r = _result(report, "liveness.stuck.ARC2")
    assert r.verdict is Verdict.VIOLATED and r.severity == "error"
    assert "dead" in r.message
    _replays(SR3_BEYOND, r)
    # and no final state stays reachable from ARC2 (its only transition is dead)
    f = _result(report, "liveness.final.ARC2")
    assert f.verdict is Verdict.VIOLATED
    assert report.exit_code == 1


def test_stuck_paper_arc1_near_half_turn(paper_report: Report) -> None:
    """The paper's S3.at-M compares raw compass readings: when the heading at I is
    within asin(p / 2R) of +180 deg, heading - phi0 can never reach asin(p / 2R)
    inside the compass range [-180, 180] deg, and ARC1 is never left."""
    r = _result(paper_report, "liveness.stuck.ARC1")
    assert r.verdict is Verdict.VIOLATED and r.severity == "error"
    assert r.witness is not None
    regs = r.witness["trace"][-1]["registers"]
    assert regs["phi0"] + math.asin(regs["p"] / (2 * regs["R"])) > math.pi
    _replays(PAPER, r)


@pytest.mark.parametrize("state", ["SEARCH", "MEASURE", "POSITION", "ARC2", "CENTRE"])
def test_stuck_proved_on_paper(paper_report: Report, state: str) -> None:
    assert _result(paper_report, f"liveness.stuck.{state}").verdict is Verdict.PROVED


def test_nothing_stuck_on_corrected(report_of: Any) -> None:
    """``corrected`` ends its arcs on the odometer, not on raw compass readings: no
    liveness result is violated. ARC1 stays unknown (a warning, which does not
    decide the exit code): it is stuck when the odometer at I lies within the arc
    length of the end of its declared range (-1e6 mm), which z3 reaches in 6 ticks
    but whose realisation under max_step (50 mm a tick) takes about 40000 ticks,
    more than a witness may have; the reason says so."""
    report = report_of("corrected")
    lv = [r for r in report.results if r.kind.startswith("liveness.")]
    assert {r.kind for r in lv} >= {"liveness.stuck", "liveness.final"}
    assert not [r.id for r in lv if r.verdict is Verdict.VIOLATED]
    assert [r.id for r in lv if r.verdict is not Verdict.PROVED] == ["liveness.stuck.ARC1"]
    arc1 = _result(report, "liveness.stuck.ARC1")
    assert arc1.severity == "warning"
    assert "realised under max_step it takes at least" in arc1.message
    assert all(r.verdict is Verdict.PROVED for r in lv if r.kind == "liveness.final")
    assert report.exit_code == 0


def test_final_unreachable_from_a_loop(report_of_text: Any) -> None:
    report = report_of_text(LOOP)
    for state in ("ARC1", "ARC2"):
        r = _result(report, f"liveness.final.{state}")
        assert r.verdict is Verdict.VIOLATED and r.severity == "error", r.message
        assert set(r.details["closure"]) == {"ARC1", "ARC2"}
        _replays(LOOP, r)
    # CENTRE is never entered, so not even the search leads to PARKED any more
    r = _result(report, "liveness.final.SEARCH")
    assert r.verdict is Verdict.VIOLATED
    assert "PARKED" not in r.details["closure"] and "CENTRE" not in r.details["closure"]


def test_final_proved_on_paper_search_loop_is_not_a_deadlock(paper_report: Report) -> None:
    r = _result(paper_report, "liveness.final.MEASURE")
    assert r.verdict is Verdict.PROVED
    assert r.details["path"][0] == "S1.gap-found"
