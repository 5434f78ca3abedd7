"""k-induction rests on its base case: an invariant is proved k-inductive only when
the bounded model checker found every depth up to k unsat (an unknown or an
unconfirmed z3 trace there is no base case)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from baliza.rules import load_text
from baliza.rules.loader import bundled_tables
from baliza.verify.checks import check_results
from baliza.verify.results import Verdict
from baliza.verify.solver.analysis import Analysis

# the latched gap length now grows with the odometer: the register ranges are no
# longer proved by the inductive candidate set, R's range is 2-inductive
PAPER = Path(bundled_tables()["paper"]).read_text()
EDITED = PAPER.replace("set: {p: odometer - x_gap}", "set: {p: odometer + x_gap}")


def _range_r() -> Any:
    table = load_text(EDITED, "edited.yaml")
    return next(r for r in check_results(table) if r.id == "register.range.R")


def test_range_is_k_inductive_on_the_edit() -> None:
    assert EDITED != PAPER
    r = _range_r()
    assert r.verdict is Verdict.PROVED
    assert "2-inductive" in r.message


def test_no_induction_without_its_base_case(monkeypatch: pytest.MonkeyPatch) -> None:
    real = Analysis.find

    def find(self: Analysis, target: Any, depth: int, accept: Any, start: int = 1,
             **kw: Any) -> Any:
        if start == 1 and depth == self.options.induction:
            # the base-case search of an invariant gives up
            return Verdict.UNKNOWN, None, "solver: resource limit (simulated) at depth 2"
        return real(self, target, depth, accept, start=start, **kw)

    monkeypatch.setattr(Analysis, "find", find)
    r = _range_r()
    assert r.verdict is Verdict.UNKNOWN
    assert "base case not established" in r.message
