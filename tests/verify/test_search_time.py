"""``search --time S`` holds inside a simulation: a long run stops at the limit, unjudged."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import Table, load
from baliza.verify.closedloop.search import format_result, search
from baliza.verify.closedloop.space import preset_space

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def still_file(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The paper table whose SEARCH state never moves: every run lasts until t_max."""
    text = (ROOT / "rules" / "tables" / "paper.yaml").read_text(encoding="utf-8")
    old = "  SEARCH:\n    initial: true\n    speed: v_search\n"
    assert old in text
    f = tmp_path_factory.mktemp("still") / "stands-still.yaml"
    f.write_text(text.replace(old, "  SEARCH:\n    initial: true\n    speed: 0\n"),
                 encoding="utf-8")
    return str(f)


@pytest.fixture(scope="module")
def still(still_file: str) -> Table:
    return load(still_file)


@pytest.mark.parametrize("method", ["random", "hypothesis", "guided"])
def test_time_limit_stops_a_long_simulation(still: Table, still_file: str,
                                            method: str) -> None:
    sp = preset_space("paper", still)
    t0 = time.perf_counter()
    # one simulation of 3600 s takes ~45 s of wall time: only the deadline ends it
    r = search(still, still_file, sp, method=method, budget=None, time_s=1.5, t_max=3600.0)
    wall = time.perf_counter() - t0
    assert wall < 4.0, f"the search ran {wall:.1f} s past a 1.5 s limit"
    assert r.stopped_by == "time" and r.interrupted == 1
    # the stopped run is no counterexample (no timeout violation) and is not counted
    assert r.counterexample is None and r.examples == 0 and r.outcomes == {}
    assert "stopped by the time limit of 1.5 s" in format_result(r, still)
    assert r.to_json()["interrupted"] == 1


def test_without_a_time_limit_the_same_run_is_a_timeout(still: Table, still_file: str) -> None:
    sp = preset_space("paper", still)
    r = search(still, still_file, sp, method="random", budget=1, t_max=2.0,
               properties=["no-timeout"])
    assert r.counterexample is not None and r.counterexample.property == "no-timeout"
    assert r.interrupted == 0


def test_cli_search_time_is_honoured(still_file: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    t0 = time.perf_counter()
    code = main(["search", still_file, "--time", "1.5", "--t-max", "3600", "--json"])
    wall = time.perf_counter() - t0
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and wall < 6.0
    assert data["stopped_by"] == "time" and data["interrupted"] == 1
    assert data["counterexample"] is None


def test_a_stopped_run_is_never_judged(still: Table) -> None:
    from baliza.verify.closedloop.properties import PropertyJudge
    from baliza.verify.closedloop.world import Scenario, simulate

    sc = Scenario(65.0, 900.0, t_max=3600.0)
    out = simulate(still, sc, record=False, deadline=time.perf_counter() + 0.05)
    assert out.kind == "stopped"
    with pytest.raises(ValueError, match="cannot be judged"):
        PropertyJudge(still).judge(sc, out)
