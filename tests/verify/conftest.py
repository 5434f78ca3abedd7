"""Shared fixtures of the verification tests: reports are computed once per session."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import pytest

from rules import load, load_text
from verify.bmc import Options
from verify.checks import run_checks
from verify.results import Report

#: Per-query budget of the tests (z3 resource units): deterministic like the
#: default (``verify.budget.DEFAULT_RLIMIT``) but smaller, so that the queries that
#: end ``unknown`` on the seeded variants cost little; every answered query of
#: the shipped tables and defects needs < 1M (``benchmarks/bench_rlimit.py``).
TEST_RLIMIT = 3_000_000


@cache
def _report_of(source: str) -> Report:
    """The check report of a table path or bundled name (cached)."""
    return run_checks(load(source), Options(rlimit=TEST_RLIMIT))


@cache
def _report_of_text(text: str) -> Report:
    return run_checks(load_text(text, "<variant>"), Options(rlimit=TEST_RLIMIT))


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
