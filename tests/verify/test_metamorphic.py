"""Metamorphic tests: transformations that must leave every verdict unchanged."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from baliza.rules.loader import bundled_tables
from baliza.verify.results import Report, Verdict

PAPER = Path(bundled_tables()["paper"]).read_text()

GO = """  - id: S3.go
    from: PLAN
    to: ARC1
    when: R >= R_min
    step: "step 3: R >= R_min, the maneuver may start"
"""
REFUSE = """  - id: S3.refuse
    from: PLAN
    to: SEARCH
    when: R < R_min
    step: "step 3: R smaller than R_min, the vehicle cannot park here; search again"
"""


def _verdicts(report: Report, rename: dict[str, str] | None = None) -> dict[str, Verdict]:
    out = {}
    for r in report.results:
        rid = r.id
        for a, b in (rename or {}).items():
            rid = re.sub(rf"\b{a}\b", b, rid)
        out[rid] = r.verdict
    return out


def test_renamed_states(report_of: Any, report_of_text: Any) -> None:
    names = {"ARC1": "TURN_IN", "ARC2": "TURN_OUT", "MEASURE": "COUNTING"}
    text = PAPER
    for a, b in names.items():
        text = re.sub(rf"\b{a}\b", b, text)
    base = _verdicts(report_of("paper"))
    got = _verdicts(report_of_text(text), {b: a for a, b in names.items()})
    assert got == base


def test_reordered_independent_transitions(report_of: Any, report_of_text: Any) -> None:
    assert GO + REFUSE in PAPER
    text = PAPER.replace(GO + REFUSE, REFUSE + GO)
    base = _verdicts(report_of("paper"))
    got = _verdicts(report_of_text(text))
    assert got == base


def test_tautology_conjuncts(report_of: Any, report_of_text: Any) -> None:
    text = PAPER.replace("when: R >= R_min\n", "when: R >= R_min and true\n")
    text = text.replace("when: SF1 > d_min + W\n", "when: SF1 > d_min + W and W > 0\n")
    text = text.replace("when: SR3 <= s\n", "when: (SR3 <= s) and (true or SR3 > 0)\n")
    assert text != PAPER
    base = _verdicts(report_of("paper"))
    got = _verdicts(report_of_text(text))
    assert got == base
