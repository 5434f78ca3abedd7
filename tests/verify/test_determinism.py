"""Verdicts depend on the deterministic z3 budget (``rlimit``), not on the clock.

Every query has ``Options.rlimit`` resource units (counted from the start of each
``check`` call) and a wall-clock backstop (``Options.timeout``) far above what
any query needs: the same table gives the same verdicts whatever the backstop,
and whatever the machine load.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import z3

from baliza.main import main
from baliza.rules import load
from baliza.verify.checks import check_results, run_checks
from baliza.verify.geometry import geometry_results
from baliza.verify.results import Report, Result, Verdict
from baliza.verify.solver.options import Options, new_solver, timed_check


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
    before: every ``run_checks`` builds its terms in a z3 context of its own (passed
    explicitly to every term and solver, :class:`verify.solver.encode.Ctx`), so z3's
    term numbering -- which its heuristics break ties by -- does not carry the
    history of earlier runs, and a query right at the limit ends the same way in
    both."""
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
    zc = z3.Context()
    s = new_solver(Options(rlimit=50_000), zc)
    x, y = z3.Reals("det.x det.y", zc)
    s.add(x * x + y * y == 2, x > 0, y > 0)
    for i in range(200):
        res, why = timed_check(s, Options(rlimit=50_000), x * y > i / 1000.0, x + y < 5)
        assert res == z3.sat, why
    hard = new_solver(Options(rlimit=50_000), zc)
    xs = [z3.Real(f"det.a{i}", zc) for i in range(6)]
    hard.add(z3.Sum([v * v * v for v in xs]) == 7,
             z3.Sum([a * b for a, b in zip(xs, xs[1:], strict=False)]) == 3, *[v > 0 for v in xs])
    res, why = timed_check(hard, Options(rlimit=50_000))
    assert res == z3.unknown and "resource limit of 50,000" in why


ROOT = Path(__file__).resolve().parents[2]
#: the folders installed as the ``baliza`` package
PACKAGE_FOLDERS = ("cli", "rules", "fsm", "sim", "verify")


def test_no_private_z3_state_in_the_package() -> None:
    """The z3 context is passed explicitly: no module swaps or reads z3's default
    (module-private) context."""
    pattern = re.compile(r"_main_ctx|main_ctx\(")
    found = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
             for folder in PACKAGE_FOLDERS for path in sorted((ROOT / folder).rglob("*.py"))
             for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
             if pattern.search(line)]
    assert not found, "\n".join(found)


def _outcome(results: list[Result]) -> dict[str, object]:
    return {r.id: (r.verdict, r.message, json.dumps(r.witness, sort_keys=True, default=str))
            for r in results}


def _unrelated_z3_work() -> None:
    """Terms and queries in z3's default context and in another one."""
    for zc in (None, z3.Context()):
        xs = [z3.Real(f"noise.x{i}", zc) for i in range(300)]
        s = z3.Solver(ctx=zc)
        s.add(*[a * a + b > 1 for a, b in zip(xs, xs[1:], strict=False)], xs[0] < 0)
        assert s.check() == z3.sat
        s.set("rlimit", 50_000)
        s.add(z3.Sum([v * v * v for v in xs[:6]]) == 7,
              z3.Sum([a * b for a, b in zip(xs[:6], xs[1:6], strict=False)]) == 3)
        s.check()


def _geometry(table_name: str) -> dict[str, object]:
    return _outcome(geometry_results(load(table_name), replay=False))


def test_verdicts_do_not_depend_on_earlier_z3_work() -> None:
    """The same table and options give the same verdicts, messages and witnesses
    after unrelated z3 work (in the default context and in others) and after the
    analysis of another table, in the same process. A starved budget puts many
    queries right at the resource limit, where z3's tie-breaking by term numbers
    would show any shared history. The geometry's proofs likewise."""
    opts = Options(depth=4, rlimit=20_000)
    first = _outcome(check_results(load("paper"), opts))
    geometry = _geometry("paper")
    _unrelated_z3_work()
    check_results(load(str(ROOT / "tests/data/defects/div_zero.yaml")), opts)
    _geometry("corrected")
    _unrelated_z3_work()
    assert _outcome(check_results(load("paper"), opts)) == first
    assert _geometry("paper") == geometry
    assert any(v is Verdict.UNKNOWN for v, _, _ in first.values())


def test_the_analysis_never_uses_the_default_context(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every term and solver of a check (and of the geometry's proofs) is made in the
    run's own context: with z3's default context made unavailable (``z3.main_ctx``,
    the public accessor every constructor falls back to without a context), the
    checks still run."""
    import z3.z3 as z3core

    def no_default() -> z3.Context:
        raise AssertionError("a z3 term or solver was made in the default context")

    monkeypatch.setattr(z3core, "main_ctx", no_default)
    with pytest.raises(AssertionError):
        z3.Real("probe")
    results = check_results(load(str(ROOT / "tests/data/defects/asin_domain.yaml")),
                            Options(depth=4, rlimit=200_000))
    assert results
    assert geometry_results(load("paper"), replay=False)
