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

import z3

from rules import load
from verify.bmc import Options, new_solver, timed_check
from verify.checks import run_checks
from verify.results import Report, Verdict


def _verdicts(report: Report) -> dict[str, Verdict]:
    return {r.id: r.verdict for r in report.results}


def test_same_verdicts_whatever_the_wall_timeout(paper_report: Report) -> None:
    table = load("paper")
    a = run_checks(table, Options(timeout=60.0))
    b = run_checks(table, Options(timeout=7.0))
    assert _verdicts(a) == _verdicts(b) == _verdicts(paper_report)
    assert all(r.verdict is not Verdict.UNKNOWN for r in a.results)


def _cli(*args: str) -> dict[str, object]:
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "verify", "check", "paper", "--format",
                           "json", "--depth", "4", "--rlimit", "20000", *args],
                          cwd=root, capture_output=True, text=True, check=False)
    assert proc.returncode == 3, proc.stderr
    data = json.loads(proc.stdout)
    return {r["id"]: (r["verdict"], r["message"]) for r in data["results"]}


def test_starved_budget_gives_the_same_unknowns() -> None:
    """With a tiny budget many queries give up -- in a fresh process always the same
    ones, for the resource limit (never the clock), and the reason says so.

    (In one process, z3's term table keeps the history of earlier runs, which can
    move a query that sits right at the limit; the default budget leaves a > 10x
    margin over every answered query for that reason.)"""
    a = _cli("--timeout", "60")
    b = _cli("--timeout", "9")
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
