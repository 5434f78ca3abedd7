"""Traceability: step citations, element spans, the matrix of the bundled tables."""

from __future__ import annotations

from pathlib import Path

import pytest

from baliza.rules import load
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.review.trace import NO_STEP, OTHER, category, cited_steps, elements, matrix


@pytest.mark.parametrize("text,steps", [
    ("step 1: forward", (1,)),
    ("step 2/3: stopped at I", (2, 3)),
    ("step 4 (corrected): the second arc", (4,)),
    ("Steps 3-5", (3, 4, 5)),
    ("steps 1, 2 and 4", (1, 2, 4)),
    ("Eq. 5 with step 2", ()),
    ("", ()),
])
def test_cited_steps(text: str, steps: tuple[int, ...]) -> None:
    assert cited_steps(text) == steps


def test_element_spans_of_paper() -> None:
    table = load("paper")
    lines = Path(table.file).read_text(encoding="utf-8").splitlines()
    els = {e.name: e for e in elements(table, lines)}
    start = els["S1.gap-start"]
    assert lines[start.line - 1].strip() == "- id: S1.gap-start"
    assert lines[start.end - 1].strip().startswith("step:")
    assert els["PARKED"].end < els["S1.gap-start"].line
    assert els["S5.centred"].end < next(i + 1 for i, s in enumerate(lines)
                                        if s.startswith("maneuver:"))
    assert els["PLAN"].steps == (2, 3)


@pytest.mark.parametrize("name", ["paper", "paper-full-lock", "corrected"])
def test_matrix_has_the_five_steps(name: str) -> None:
    table = load(name)
    lines = Path(table.file).read_text(encoding="utf-8").splitlines()
    rows = matrix(table, lines, [])
    assert [r.label for r in rows] == [f"step {n}" for n in range(1, 6)]


def test_results_are_matched_by_line_and_by_id() -> None:
    table = load("paper")
    lines = Path(table.file).read_text(encoding="utf-8").splitlines()
    go = table.transition("S3.go")
    results = [
        Result("guard.x", "guard.x", Verdict.PROVED, Location.of(go.guard_loc), "in S3.go"),
        Result("guard.overlap.PLAN.S3.go~S3.refuse", "guard.overlap", Verdict.PROVED,
               None, "by id"),
        Result("structure.unused.input.SF2", "structure.unused", Verdict.VIOLATED,
               Location(table.file, 39, 3), "SF2", severity="warning"),
        Result("guard.gap.SEARCH", "guard.gap", Verdict.VIOLATED, None, "note",
               severity="info"),
    ]
    rows = {r.label: r for r in matrix(table, lines, results)}
    assert rows["step 3"].results == [0, 1]
    assert rows["step 1"].results == [3]
    assert rows[OTHER].results == [2]
    assert NO_STEP not in rows
    assert [category(r) for r in results] == ["proved", "proved", "violated", "note"]
