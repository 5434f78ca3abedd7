"""``baliza verify``: the closed-loop search wired in (``verify.checks.closed_loop_results``).

A counterexample is a ``violated`` error ``closed-loop.<property>`` whose witness
carries the ``baliza sim`` replay command (and the replay reproduces it); no
counterexample is an ``unknown`` *info* result -- a search is not a proof -- that
neither fails the run nor makes it inconclusive.
"""

from __future__ import annotations

import contextlib
import io
import json
import shlex
from collections.abc import Callable
from typing import Any

import pytest

from baliza.main import main
from baliza.rules import load
from baliza.verify import checks
from baliza.verify.checks import SEARCH_BUDGET, closed_loop_results
from baliza.verify.report import to_junit, to_text
from baliza.verify.results import Report, Verdict


@pytest.fixture(scope="module")
def verify_paper(memo_checks: Callable[..., Any]) -> tuple[int, dict[str, Any]]:
    """``baliza verify --format json`` (default table: paper): exit code, document; run
    once (the z3 checks shared with the session's analysis of paper, see conftest)."""
    buf = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(buf):
        mp.setattr(checks, "check_results", memo_checks)
        rc = main(["verify", "--format", "json", "--rlimit", "3000000"])
    return rc, json.loads(buf.getvalue())


def test_verify_paper_fails_on_the_closed_loop_counterexample(
        verify_paper: tuple[int, dict[str, Any]], capsys: pytest.CaptureFixture[str]) -> None:
    rc, data = verify_paper
    assert rc == 1 and data["verdict"] == "violated" and data["exit_code"] == 1
    cl = [r for r in data["results"] if r["kind"].startswith("closed-loop.")
          and r["kind"] != "closed-loop.certify"]
    assert len(cl) == 1
    r = cl[0]
    assert r["kind"] == "closed-loop.acceptance" and r["id"] == "closed-loop.acceptance"
    assert r["verdict"] == "violated" and r["severity"] == "error"
    assert "aligned" in r["message"] and "replay: baliza sim paper" in r["message"]
    w = r["witness"]
    assert w["replay"] == "baliza sim paper --d 39.0 --p 771.0 --seed 0"
    assert w["values"] == {"d": 39.0, "p": 771.0}
    assert w["acceptance"]["aligned"] is False and w["outcome"] == "parked"
    assert [f["rule"] for f in w["rules_fired"]][-1] == "S5.centred"
    # location: the rule that ended the last step before the final one (S4.near-rear
    # ends the second arc too early); related: every transition fired, in order, and
    # the missed criterion with its measured value and threshold
    table = load("paper")
    near_rear = next(t for t in table.transitions if t.id == "S4.near-rear")
    assert r["location"]["line"] == near_rear.loc.line
    aligned = next(c for c in table.acceptance if c.id == "aligned")
    steps = [x for x in r["related"] if x["step"]]
    assert [x["message"].split(": ", 1)[1].split(" ")[0] for x in steps] == \
        [f["rule"] for f in w["rules_fired"]]
    (crit,) = [x for x in r["related"] if not x["step"]]
    assert crit["location"]["line"] == aligned.loc.line
    assert "measured" in crit["message"] and "threshold <= 0.0349066" in crit["message"]
    assert r["details"]["budget"] == SEARCH_BUDGET and r["details"]["seed"] == 0
    assert r["details"]["simulations"] <= 2 * SEARCH_BUDGET
    # the replay command reproduces the run exactly (same final pose)
    argv = shlex.split(w["replay"])
    assert argv[0] == "baliza"
    capsys.readouterr()
    assert main([*argv[1:], "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["final_pose"] == w["final_pose"]
    assert sim["acceptance"]["criteria"]["aligned"] is False


def test_corrected_table_not_failed_by_the_search() -> None:
    table = load("corrected")
    results = closed_loop_results(table, "corrected")
    assert len(results) == 1
    r = results[0]
    assert r.kind == "closed-loop.search"
    assert r.verdict is Verdict.UNKNOWN and r.severity == "info"
    assert f"searched {SEARCH_BUDGET} simulations of space paper" in r.message
    assert "no counterexample (a search is not a proof)" in r.message
    report = Report(table.id, table.file, results)
    # an info result neither fails the run nor makes it inconclusive
    assert report.verdict is Verdict.PROVED and report.exit_code == 0
    junit = to_junit(report)
    assert "<skipped" in junit and "<failure" not in junit and "<error" not in junit
    assert "not a proof" in to_text(report)


def test_search_is_deterministic_and_can_be_disabled() -> None:
    table = load("paper")
    assert closed_loop_results(table, "paper", budget=0) == []
    a = closed_loop_results(table, "paper", budget=2, seed=0)
    b = closed_loop_results(table, "paper", budget=2, seed=0)
    assert [(r.id, r.verdict, r.message, r.witness) for r in a] == \
        [(r.id, r.verdict, r.message, r.witness) for r in b]


def test_search_options_validated(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "paper", "--search-budget", "-1"]) == 2
    assert "--search-budget" in capsys.readouterr().err


def test_cli_default_budget_is_the_library_default() -> None:
    """``baliza verify --search-budget`` defaults to the library's budget (kept as a
    literal in the command module so that parsing the command line stays light)."""
    from baliza.commands.verify import SEARCH_BUDGET as CLI_BUDGET

    assert CLI_BUDGET == SEARCH_BUDGET


def test_verify_paper_has_a_coarse_certificate(verify_paper: tuple[int, dict[str, Any]]
                                               ) -> None:
    """Four 2.5 mm cells spread over the domain, each decided for every run in it: an
    info result (a proof for those cells only), never an error on paper."""
    _, data = verify_paper
    (r,) = [r for r in data["results"] if r["kind"] == "closed-loop.certify"]
    assert r["verdict"] == "proved" and r["severity"] == "info"
    assert "4 cells of 2.5 mm" in r["message"] and "for these cells only" in r["message"]
    cells = r["details"]["cells"]
    assert len(cells) == 4
    assert {c["verdict"] for c in cells} <= {"parks", "parks-short", "refuses", "safe"}
