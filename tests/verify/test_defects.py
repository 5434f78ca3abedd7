"""Checking the checker: every seeded defect is caught, with its kind, at its line.

Each ``tests/data/defects/*.yaml`` starts with ``# expect: KIND LINE`` comments;
KIND matches a result's kind exactly (``invariant``) or as a prefix family
(``partial.division``). Also: nothing is ``proved`` that a replayed witness
refutes.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pytest

from baliza.rules import load
from baliza.verify.results import Verdict
from baliza.verify.solver.options import Options
from baliza.verify.solver.properties import invariant_prop
from baliza.verify.solver.replay import replay, violates_assumptions

DEFECTS = sorted((Path(__file__).parent.parent / "data" / "defects").glob("*.yaml"))
EXPECT = re.compile(r"^# expect: (\S+) (\d+)\s*$", re.M)
RELATED = re.compile(r"^# related: (\d+)\s*$", re.M)


def _expects(path: Path) -> list[tuple[str, int]]:
    return [(k, int(n)) for k, n in EXPECT.findall(path.read_text())]


def test_there_are_defects() -> None:
    assert len(DEFECTS) >= 10
    assert all(_expects(p) for p in DEFECTS)


@pytest.mark.parametrize("path", DEFECTS, ids=lambda p: p.stem)
def test_defect_is_caught(path: Path, report_of: Any, report_of_text: Any) -> None:
    report = report_of(str(path))
    for kind, line in _expects(path):
        hits = [r for r in report.results if r.verdict is Verdict.VIOLATED
                and r.location is not None and r.location.line == line
                and (r.kind == kind or r.kind.startswith(kind + "."))]
        assert hits, f"{path.name}: no violated {kind} at line {line}:\n" + "\n".join(
            f"{r.verdict.value} {r.kind} {r.location.line if r.location else '-'} {r.id}"
            for r in report.results if r.verdict is not Verdict.PROVED)
    if any(k not in ("invariant.vacuity",) for k, _ in _expects(path)):
        assert report.exit_code == 1
    # ``# related: LINE``: a violated error carries a related location there (the
    # edited rule, fired by the witness)
    for line in map(int, RELATED.findall(path.read_text())):
        assert any(x.location.line == line for r in report.results
                   if r.verdict is Verdict.VIOLATED and r.severity == "error"
                   for x in r.related), f"{path.name}: no related location at line {line}"


@pytest.mark.parametrize("path", DEFECTS, ids=lambda p: p.stem)
def test_every_witness_replays_in_the_reference_engine(path: Path, report_of: Any) -> None:
    """Every violated result's witness trace: its inputs, fed to a fresh reference
    engine, take the same transitions through the same states with the same
    registers, and respect every declared max_step (the default assumption)."""
    report = report_of(str(path))
    table = load(str(path))
    checked = 0
    for r in report.results:
        if r.verdict is not Verdict.VIOLATED or not r.witness or not r.witness.get("trace"):
            continue
        trace = r.witness["trace"]
        inputs = [row["inputs"] for row in trace]
        assert violates_assumptions(table, Options(), inputs) is None, r.id
        rows, err = replay(table, inputs)
        assert len(rows) == len(trace), r.id
        for got, want in zip(rows, trace, strict=True):
            assert (got["source"], got["state"], got["transition"]) == \
                (want["source"], want["state"], want["transition"]), (r.id, got["step"])
            assert got["registers"] == want["registers"], (r.id, got["step"])
        assert (err is None) == all("error" not in row for row in trace), r.id
        # the fired transitions are the result's related locations, in order
        fired = [row["transition"] for row in trace if row["transition"]]
        steps = [x.message.split(": ", 1)[1].split(" ", 1)[0] for x in r.related if x.step]
        assert steps == fired, r.id
        checked += 1
    assert checked or report.exit_code != 1 or all(
        r.witness is None or not r.witness.get("trace") for r in report.results)


@pytest.mark.parametrize("path", DEFECTS, ids=lambda p: p.stem)
def test_nothing_proved_that_a_witness_refutes(path: Path, report_of: Any,
                                                report_of_text: Any) -> None:
    report = report_of(str(path))
    table = load(str(path))
    traces = [r.witness["trace"] for r in report.results
              if r.witness and r.witness.get("trace")]
    verdicts = {r.id: r.verdict for r in report.results}
    for inv in table.invariants:
        prop = invariant_prop(table, inv)
        if verdicts.get(prop.id) is not Verdict.PROVED:
            continue
        for trace in traces:
            for row in trace:
                if "error" not in row:
                    assert prop.holds(row) is not False, (prop.id, row)
    # violated invariants: the witness replays and breaks the invariant in floats
    for r in report.results:
        if r.kind == "invariant" and r.verdict is Verdict.VIOLATED:
            assert r.witness is not None
            trace = r.witness["trace"]
            rows, err = replay(table, [row["inputs"] for row in trace])
            assert err is None
            inv = table.invariants[[f"invariant.{i.id}" for i in table.invariants].index(r.id)]
            assert invariant_prop(table, inv).holds(rows[-1]) is False
        if r.kind.startswith("partial.") and r.verdict is Verdict.VIOLATED:
            assert r.witness is not None
            ins = [row["inputs"] for row in r.witness["trace"]]
            rows, err = replay(table, ins)
            assert err is not None
        if r.kind == "reach.state" and r.verdict is Verdict.PROVED and r.witness:
            state = r.id.split(".", 1)[1]
            assert any(row["state"] == state for row in r.witness["trace"])
            # proved-unreachable states never appear on any witness
    unreachable = {r.id.split(".", 1)[1] for r in report.results
                   if r.kind == "reach.state" and r.verdict is Verdict.VIOLATED}
    for trace in traces:
        for row in trace:
            assert row["state"] not in unreachable
            for v in row["inputs"].values():
                assert isinstance(v, float) and (math.isnan(v) or math.isfinite(v))
