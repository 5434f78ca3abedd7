"""Shared fixtures of the verification tests: reports are computed once per session."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from rules import load, load_text
from rules.model import Table
from verify.bmc import Options
from verify.checks import run_checks
from verify.results import Report

#: Per-query budget of the tests (z3 resource units): deterministic like the
#: default (``verify.budget.DEFAULT_RLIMIT``) but smaller, so that the queries that
#: end ``unknown`` on the seeded variants cost little; every answered query of
#: the shipped tables and defects needs < 1M (``benchmarks/bench_rlimit.py``).
TEST_RLIMIT = 3_000_000


_RUNS: dict[tuple[Any, ...], Report] = {}


def memo_run_checks(table: Table, options: Options | None = None, *, geometry: bool = False,
                    closed_loop: bool = False, **kw: Any) -> Report:
    """:func:`verify.checks.run_checks`, memoised for the session by the table's file
    and its text, the options and the flags: verdicts are a deterministic function
    of exactly these (``rlimit`` budgets, a fresh z3 context per run). Runs with the
    geometry or the closed-loop search, and tables without a readable file, are not
    memoised."""
    path = Path(table.file)
    if geometry or closed_loop or not path.is_file():
        return run_checks(table, options, geometry=geometry, closed_loop=closed_loop, **kw)
    key = (str(path.resolve()), path.read_text(encoding="utf-8"), options or Options())
    if key not in _RUNS:
        _RUNS[key] = run_checks(table, options)
    return _RUNS[key]


@cache
def _report_of(source: str) -> Report:
    """The check report of a table path or bundled name (cached)."""
    return memo_run_checks(load(source), Options(rlimit=TEST_RLIMIT))


@cache
def _report_of_text(text: str) -> Report:
    return run_checks(load_text(text, "<variant>"), Options(rlimit=TEST_RLIMIT))


@pytest.fixture
def shared_checks(monkeypatch: pytest.MonkeyPatch) -> None:
    """CLI tests: ``baliza check`` reuses the session's analyses of the same table with
    the same options (``--rlimit 3000000`` = :data:`TEST_RLIMIT` and the defaults)."""
    monkeypatch.setattr("verify.checks.run_checks", memo_run_checks)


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
