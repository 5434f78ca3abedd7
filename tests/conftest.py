"""Shared fixtures: the shipped paper table and the test data folders."""

from __future__ import annotations

import sys
from pathlib import Path

# pytest puts this folder on sys.path for this conftest; tests/rules, tests/fsm
# and tests/sim would then shadow the packages of the same names (the editable
# install finds them only after sys.path). Keep the project root in front.
ROOT = Path(__file__).resolve().parents[1]
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))

import pytest  # noqa: E402

from rules import Table, load  # noqa: E402

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def paper() -> Table:
    """The bundled ``paper`` table, loaded once."""
    return load("paper")


@pytest.fixture(scope="session")
def bad_dir() -> Path:
    """``tests/data/bad``: one rule file per failure mode."""
    return DATA / "bad"
