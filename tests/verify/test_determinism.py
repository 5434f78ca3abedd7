"""Verdicts depend on the deterministic z3 budget (``rlimit``), not on the clock.

Every query has ``Options.rlimit`` resource units (counted from the start of each
``check`` call) and a wall-clock backstop (``Options.timeout``) far above what
any query needs: the same table gives the same verdicts whatever the backstop,
and whatever the machine load.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import z3

from baliza.main import main
from baliza.rules import load
from baliza.verify.checks import run_checks
from baliza.verify.results import Report, Verdict
from baliza.verify.solver.bmc import Options, new_solver, timed_check


def _verdicts(report: Report) -> dict[str, Verdict]:
    return {r.id: r.verdict for r in report.results}


def test_same_verdicts_whatever_the_wall_timeout(paper_report: Report) -> None:
    # paper_report: a smaller rlimit and a 60 s backstop, computed earlier in the session
    table = load("paper")
    b = run_checks(table, Options(timeout=7.0))
    assert _verdicts(b) == _verdicts(paper_report)
    assert all(r.verdict is not Verdict.UNKNOWN for r in b.results)


STARVED = ("--depth", "4", "--rlimit", "20000")


def _ids(data: dict[str, Any]) -> dict[str, object]:
    return {r["id"]: (r["verdict"], r["message"]) for r in data["results"]}


def test_starved_budget_gives_the_same_unknowns(capsys: pytest.CaptureFixture[str]) -> None:
    """With a tiny budget many queries give up -- always the same ones, for the
    resource limit (never the clock), and the reason says so.

    One run in a fresh process, one in this process after whatever the session ran
    before: every ``run_checks`` builds its terms in a fresh z3 context
    (``verify.z3terms.fresh_context``), so z3's term numbering -- which its
    heuristics break ties by -- does not carry the history of earlier runs, and a
    query right at the limit ends the same way in both."""
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "baliza", "check", "paper", "--format",
                           "json", *STARVED, "--timeout", "60"],
                          cwd=root, capture_output=True, text=True, check=False)
    assert proc.returncode == 3, proc.stderr
    a = _ids(json.loads(proc.stdout))
    capsys.readouterr()
    assert main(["check", "paper", "--format", "json", *STARVED, "--timeout", "9"]) == 3
    b = _ids(json.loads(capsys.readouterr().out))
    assert a == b
    unknown = [m for v, m in a.values() if v == "unknown"]
    assert unknown
    assert not any("backstop" in m for m in unknown)
    assert any("resource limit of 20,000" in m for m in unknown)


def test_rlimit_counts_per_query() -> None:
    """z3's ``rlimit`` is per ``check`` call: many cheap queries on one solver never
    exhaust it, while a hard one is cut at the limit (deterministically)."""
    s = new_solver(Options(rlimit=50_000))
    x, y = z3.Reals("det.x det.y")
    s.add(x * x + y * y == 2, x > 0, y > 0)
    for i in range(200):
        res, why = timed_check(s, Options(rlimit=50_000), x * y > i / 1000.0, x + y < 5)
        assert res == z3.sat, why
    hard = new_solver(Options(rlimit=50_000))
    xs = [z3.Real(f"det.a{i}") for i in range(6)]
    hard.add(z3.Sum([v * v * v for v in xs]) == 7,
             z3.Sum([a * b for a, b in zip(xs, xs[1:], strict=False)]) == 3, *[v > 0 for v in xs])
    res, why = timed_check(hard, Options(rlimit=50_000))
    assert res == z3.unknown and "resource limit of 50,000" in why
