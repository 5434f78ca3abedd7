"""The search at CI budget on every shipped table and on the seeded-defect tables.

Expected results of the shipped tables (default space ``paper``: d in
[0.15 W, 0.40 W], p in [p_min, 2 L], nominal start, no noise, no faults):

``corrected``
    nothing found (every property holds on the paper's experiment).
``paper``, ``paper-full-lock``
    ``acceptance`` violated: the faithful readings park but end a few degrees off
    parallel (criterion ``aligned``).

A shipped table without an entry here must at least never collide, err or time out.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import bundled_tables, load
from baliza.verify.closedloop.search import search
from baliza.verify.closedloop.space import preset_space

DEFECTS = Path(__file__).resolve().parents[1] / "data" / "search"

#: table -> (property, acceptance criterion) expected, or None for "nothing found"
EXPECTED: dict[str, tuple[str, str] | None] = {
    "corrected": None,
    "paper": ("acceptance", "aligned"),
    "paper-full-lock": ("acceptance", "aligned"),
}

CI_BUDGET = 30
SAFETY = ("no-collision", "no-controller-error", "no-timeout")


@pytest.mark.parametrize("name", sorted(bundled_tables()))
def test_shipped_table_meets_its_expected_search_result(name: str) -> None:
    table = load(name)
    space = preset_space("paper", table)
    expected = EXPECTED.get(name, None)
    props = SAFETY if name not in EXPECTED else None
    kwargs = {"properties": props} if props else {}
    result = search(table, name, space, budget=CI_BUDGET, shrink_budget=8, seed=0, **kwargs)
    if expected is None:
        assert result.counterexample is None, (
            f"{name}: {result.counterexample.property if result.counterexample else ''} "
            f"counterexample: {result.counterexample.replay if result.counterexample else ''}")
        assert result.examples == CI_BUDGET and result.stopped_by == "budget"
    else:
        cex = result.counterexample
        assert cex is not None, f"{name}: expected {expected} within {CI_BUDGET} simulations"
        prop, criterion = expected
        assert cex.property == prop
        assert cex.outcome.acceptance.criteria[criterion] is False
        assert result.search_examples <= CI_BUDGET


@pytest.mark.parametrize("defect", ["corrected-no-rmin", "paper-no-rmin"])
def test_search_finds_and_shrinks_the_collision_of_a_missing_rmin_check(
        defect: str, capsys: pytest.CaptureFixture[str]) -> None:
    rules = str(DEFECTS / f"{defect}.yaml")
    table = load(rules)
    space = preset_space("paper", table)
    result = search(table, rules, space, budget=20, shrink_budget=20, seed=0)
    cex = result.counterexample
    assert cex is not None and cex.property == "no-collision"
    assert cex.outcome.kind == "collision" and cex.outcome.collision is not None
    # shrunk to the simple end of the space: the shortest gaps
    assert cex.scenario.p < 780 and cex.scenario.d == space.d.lo
    # the printed replay command reproduces it bit for bit
    argv = shlex.split(cex.replay)
    assert argv[:2] == ["baliza", "sim"]
    assert main([*argv[1:], "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["outcome"] == "collision"
    assert data["final_pose"] == cex.outcome.to_json()["final_pose"]
    assert data["final_pose"]["x_mm"] == cex.outcome.final_pose.x  # exact float equality
    assert data["collision"] == cex.outcome.to_json()["collision"]
    assert data["replay"] == cex.replay


@pytest.mark.parametrize("method", ["random", "guided"])
def test_baselines_find_the_missing_rmin_collision(method: str) -> None:
    rules = str(DEFECTS / "corrected-no-rmin.yaml")
    table = load(rules)
    result = search(table, rules, preset_space("paper", table), method=method, budget=25,
                    seed=0, properties=["no-collision"])
    assert result.counterexample is not None
    assert result.counterexample.outcome.kind == "collision"
    assert not result.counterexample.shrunk
