"""Shared fixtures of the verification tests: reports are computed once per session."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import pytest

from rules import load, load_text
from verify.bmc import Options
from verify.checks import run_checks
from verify.results import Report


@cache
def _report_of(source: str) -> Report:
    """The check report of a table path or bundled name (cached)."""
    return run_checks(load(source), Options(timeout=5.0))


@cache
def _report_of_text(text: str) -> Report:
    return run_checks(load_text(text, "<variant>"), Options(timeout=5.0))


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
