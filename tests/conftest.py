"""Shared fixtures: the shipped paper table and the test data folders."""

from __future__ import annotations

from pathlib import Path

import pytest

from baliza.rules import Table, load

ROOT = Path(__file__).resolve().parents[1]

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def paper() -> Table:
    """The bundled ``paper`` table, loaded once."""
    return load("paper")


@pytest.fixture(scope="session")
def bad_dir() -> Path:
    """``tests/data/bad``: one rule file per failure mode."""
    return DATA / "bad"
