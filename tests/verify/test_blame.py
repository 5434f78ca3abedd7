"""Blame: related locations, causes, SARIF threads and per-result times."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from baliza.rules import load
from baliza.verify.checks import _closed_loop_location, _criteria_related, run_checks
from baliza.verify.closedloop.search import fired_rules
from baliza.verify.closedloop.world import Scenario, simulate
from baliza.verify.report import render
from baliza.verify.results import Verdict
from baliza.verify.solver.options import Options

DEFECTS = Path(__file__).resolve().parents[1] / "data" / "defects"


def _line_of(path: Path, text: str) -> int:
    return path.read_text(encoding="utf-8").splitlines().index(text) + 1


def test_wrong_target_is_blamed_on_the_edited_transition(report_of: Any) -> None:
    path = DEFECTS / "wrong_to.yaml"
    report = report_of(str(path))
    line = _line_of(path, "  - id: S3.refuse")
    inv = [r for r in report.results if r.kind == "invariant" and r.verdict is Verdict.VIOLATED]
    assert inv
    for r in inv:
        fired = [x for x in r.related if x.step]
        assert any(x.location.line == line and "S3.refuse fires, PLAN -> ARC1" in x.message
                   for x in fired), [x.message for x in r.related]
        # in firing order, from the first tick
        ticks = [int(x.message.split(":", 1)[0].split()[1]) for x in fired]
        assert ticks == sorted(ticks)


def test_follow_on_results_point_at_their_cause(report_of: Any) -> None:
    report = report_of(str(DEFECTS / "unreachable.yaml"))
    by_id = {r.id: r for r in report.results}
    dead = by_id["guard.dead.orphan-done"]
    assert dead.cause == "reach.ORPHAN" and dead.severity == "info"
    assert dead.location == by_id["reach.ORPHAN"].location
    assert by_id["reach.ORPHAN"].cause == "structure.unreachable.ORPHAN"
    root = by_id["structure.unreachable.ORPHAN"]
    assert root.cause is None and root.severity == "error" and root.verdict is Verdict.VIOLATED
    assert report.exit_code == 1


def test_acceptance_failure_blames_the_rule_and_measures_the_criterion() -> None:
    table = load("paper")
    out = simulate(table, Scenario(65.0, 900.0))
    assert out.kind == "parked" and not out.acceptance.criteria["aligned"]
    fired = fired_rules(out)
    loc = _closed_loop_location(table, "acceptance", out, fired)
    near_rear = next(t for t in table.transitions if t.id == "S4.near-rear")
    assert loc.line == near_rear.loc.line
    related, words = _criteria_related(table, out)
    (aligned,) = [x for x in related if "aligned" in x.message]
    crit = next(c for c in table.acceptance if c.id == "aligned")
    assert aligned.location.line == crit.loc.line
    measured = float(words.split("measured ", 1)[1].split(",", 1)[0])
    assert measured == abs(out.metrics.heading_error) or abs(
        measured - abs(out.metrics.heading_error)) < 1e-5 * abs(measured)
    assert "threshold <= 0.0349066" in words


def test_sarif_has_related_locations_and_a_code_flow(report_of: Any) -> None:
    report = report_of(str(DEFECTS / "wrong_to.yaml"))
    sarif = json.loads(render(report, "sarif"))
    (run,) = sarif["runs"]
    flows = [r for r in run["results"] if r.get("codeFlows")]
    assert flows
    for r in flows:
        locs = r["codeFlows"][0]["threadFlows"][0]["locations"]
        assert [x["executionOrder"] for x in locs] == list(range(len(locs)))
        assert len(r["relatedLocations"]) >= len(locs)
        assert all(x["location"]["physicalLocation"]["region"]["startLine"] >= 1 for x in locs)
    data = json.loads(render(report, "json"))
    assert any(r["related"] for r in data["results"])


def test_result_seconds_are_their_own_and_groups_are_counted_once() -> None:
    report = run_checks(load("paper"), Options(rlimit=3_000_000))
    groups = dict(report.groups)
    assert {"structure", "reachability", "induction", "guards", "liveness"} <= set(groups)
    assert sum(groups.values()) <= report.seconds * 1.01 + 0.01
    assert sum(r.seconds for r in report.results) <= report.seconds * 1.01 + 0.01
    data = json.loads(render(report, "json"))
    assert data["groups"].keys() == groups.keys()
