"""Shared fixtures of the verification tests: reports are computed once per session."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from baliza.rules import load, load_text
from baliza.rules.model import Table
from baliza.verify import checks
from baliza.verify.checks import run_checks
from baliza.verify.results import Report, Result
from baliza.verify.solver.options import Options

#: Per-query budget of the tests (z3 resource units): deterministic like the
#: default (``verify.budget.DEFAULT_RLIMIT``) but smaller, so that the queries that
#: end ``unknown`` on the seeded variants cost little; every answered query of
#: the shipped tables and defects needs < 1M (``benchmarks/bench_rlimit.py``).
TEST_RLIMIT = 3_000_000


_RUNS: dict[tuple[Any, ...], tuple[list[Result], dict[str, float]]] = {}
_check_results = checks.check_results


def memo_check_results(table: Table, options: Options | None = None,
                       timing: dict[str, float] | None = None) -> list[Result]:
    """:func:`verify.checks.check_results`, memoised for the session by the table's
    file and its text and the options: its verdicts are a deterministic function of
    exactly these (``rlimit`` budgets, a fresh z3 context per run). Tables without a
    readable file are not memoised; a memoised run fills ``timing`` with the first
    run's group times."""
    path = Path(table.file)
    if not path.is_file():
        return _check_results(table, options, timing)
    key = (str(path.resolve()), path.read_text(encoding="utf-8"), options or Options())
    if key not in _RUNS:
        times: dict[str, float] = {}
        _RUNS[key] = (_check_results(table, options, times), times)
    results, times = _RUNS[key]
    if timing is not None:
        timing.update(times)
    return list(results)


def _run(table: Table) -> Report:
    t0 = time.perf_counter()
    return Report(table.id, table.file, memo_check_results(table, Options(rlimit=TEST_RLIMIT)),
                  time.perf_counter() - t0)


@cache
def _report_of(source: str) -> Report:
    """The check report of a table path or bundled name (cached)."""
    return _run(load(source))


@cache
def _report_of_text(text: str) -> Report:
    return run_checks(load_text(text, "<variant>"), Options(rlimit=TEST_RLIMIT))


@pytest.fixture(scope="session")
def memo_checks() -> Callable[[Table, Options | None], list[Result]]:
    """The memoised :func:`verify.checks.check_results` (for module-scoped fixtures)."""
    return memo_check_results


@pytest.fixture
def shared_checks(monkeypatch: pytest.MonkeyPatch) -> None:
    """CLI tests: ``baliza check``/``verify`` reuse the session's analyses of the same
    table with the same options (``--rlimit 3000000`` = :data:`TEST_RLIMIT` and the
    defaults); geometry and the closed-loop search still run."""
    monkeypatch.setattr(checks, "check_results", memo_check_results)


@pytest.fixture(scope="session")
def report_of() -> Callable[[str], Report]:
    """``report_of(source)``: the cached report of a table path or bundled name."""
    return _report_of


@pytest.fixture(scope="session")
def report_of_text() -> Callable[[str], Report]:
    """``report_of_text(yaml)``: the cached report of a table given as text."""
    return _report_of_text


@pytest.fixture(scope="session")
def paper_report() -> Report:
    return _report_of("paper")
