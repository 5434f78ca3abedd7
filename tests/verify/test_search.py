"""``verify.search``: the space, the properties, determinism, the CLI and the replay."""

from __future__ import annotations

import json
import math
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.main import main
from baliza.rules import Table, load
from baliza.verify.closedloop.properties import PropertyJudge
from baliza.verify.closedloop.search import fired_rules, search
from baliza.verify.closedloop.space import (
    FAULT_MENU,
    PRESETS,
    SearchSpace,
    SpaceError,
    load_space,
    parse_range_option,
    preset_space,
)
from baliza.verify.closedloop.space import Interval as Iv
from baliza.verify.closedloop.world import Scenario, parse_world_options, simulate

ROOT = Path(__file__).resolve().parents[2]
DEFECT = str(ROOT / "tests" / "data" / "search" / "corrected-no-rmin.yaml")


@pytest.fixture(scope="module")
def corrected() -> Table:
    return load("corrected")


# -- the space -------------------------------------------------------------------------


def test_paper_preset_is_the_papers_experiment(corrected: Table) -> None:
    sp = preset_space("paper", corrected)
    c = corrected.constants
    assert sp.d == Iv(0.15 * c["W"], 0.40 * c["W"])
    assert sp.p == Iv(c["p_min"], 2 * c["L"])
    assert sp.varying() == ["d", "p"] and sp.n_unit == 2
    assert sp.noise == (False,) and sp.n_faults == 0


def test_space_file_yaml_with_expressions_and_overrides(tmp_path: Path,
                                                        corrected: Table) -> None:
    f = tmp_path / "space.yaml"
    f.write_text("preset: wide\np: [p_min - 50, 3 * L]\nstart_heading: [-1 deg, 1 deg]\n"
                 "noise: false\nfaults: [dropout, stuck]\nmax_faults: 2\n")
    sp = load_space(f, corrected)
    assert sp.p.lo == pytest.approx(corrected.constants["p_min"] - 50)
    assert sp.p.hi == 3 * corrected.constants["L"]
    assert sp.start_heading.hi == pytest.approx(math.radians(1))
    assert sp.noise == (False,) and sp.faults == ("dropout", "stuck") and sp.n_faults == 2
    assert sp.kerb_gap == Iv(30, 100)  # from the preset


@pytest.mark.parametrize("text, suffix, message", [
    ("d: [1, 2]\nd: [3, 4]\n", ".yaml", "duplicate"),
    ('{"d": [40, 50], "d": [41, 42]}', ".json", "duplicate"),
    ("dd: [1, 2]\n", ".yaml", "unknown dimension"),
    ("p: [900, 800]\n", ".yaml", "empty range"),
    ("p: [1, 2, 3]\n", ".yaml", "expected [lo, hi]"),
    ("p: [nope, 2]\n", ".yaml", "p[0]"),
    ("noise: maybe\n", ".yaml", "noise"),
    ("faults: [meteor]\n", ".yaml", "unknown fault"),
    ("- 1\n- 2\n", ".yaml", "mapping"),
    ("d: [1, 2\n", ".yaml", "invalid YAML"),
    ('{"d": [1, 2]', ".json", "invalid JSON"),
    ("preset: moon\n", ".yaml", "unknown space preset"),
])
def test_bad_space_files_are_rejected_clearly(tmp_path: Path, corrected: Table, text: str,
                                              suffix: str, message: str) -> None:
    f = tmp_path / f"space{suffix}"
    f.write_text(text)
    with pytest.raises(SpaceError, match=message.replace("[", r"\[")):
        load_space(f, corrected)


def test_bad_space_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("d: [1, 2]\nd: [1, 2]\n")
    assert main(["search", "corrected", "--space", str(f)]) == 2
    assert "duplicate" in capsys.readouterr().err
    assert main(["search", "corrected", "--space", str(tmp_path / "missing.yaml")]) == 2
    assert main(["search", "corrected", "--range", "start_heading=1,0"]) == 2
    assert main(["search", "corrected", "--property", "no-such"]) == 2
    assert main(["search", "corrected", "--budget", "0"]) == 2
    assert main(["search", "corrected", "--method", "magic"]) == 2
    assert main(["search", "corrected", "--plot", "x.gif"]) == 2
    assert main(["search", "no/such/table.yaml"]) == 2


def test_range_options() -> None:
    assert parse_range_option("p=600,960") == ("p", [600.0, 960.0])
    assert parse_range_option("start_heading=-1 deg,1 deg") == ("start_heading",
                                                                ["-1 deg", "1 deg"])
    assert parse_range_option("kerb_gap=30") == ("kerb_gap", 30.0)
    assert parse_range_option("noise=both") == ("noise", [False, True])
    assert parse_range_option("seed=3") == ("seed", [3, 3])
    assert parse_range_option("faults=dropout,spike") == ("faults", ["dropout", "spike"])
    with pytest.raises(SpaceError):
        parse_range_option("p")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=0, max_size=40))
def test_decode_stays_in_the_space_and_replays_as_parsed(u: list[float]) -> None:
    table = load("corrected")
    sp = preset_space("faults", table).with_ranges({"max_faults": 2}, table)
    u = (u + [0.5] * sp.n_unit)[: sp.n_unit]
    vals = sp.decode(u)
    for name in sp.varying():
        iv = sp.interval(name)
        assert iv is not None and iv.lo <= vals[name] <= iv.hi
    sc = sp.scenario(vals)
    argv = shlex.split(sc.replay_command("corrected"))
    # the replay command's --world options parse back to the same world
    worlds = [argv[i + 1] for i, a in enumerate(argv) if a == "--world"]
    assert parse_world_options(worlds) == dict(sc.world)
    faults = [argv[i + 1] for i, a in enumerate(argv) if a == "--fault"]
    assert tuple(faults) == sc.faults
    from baliza.sim import FaultSet

    assert len(FaultSet.parse(list(sc.faults))) == len(sc.faults)


def test_scenario_omits_defaults(corrected: Table) -> None:
    sp = preset_space("wide", corrected)
    sc = sp.scenario({"d": 50.0, "p": 800.0, "start_lateral": 0.0, "kerb_gap": 50.0,
                      "noise": False, "seed": 77})
    assert sc.world == {"start_offset": 0.0} or "start_lateral" not in sc.world
    assert "kerb_gap" not in sc.world and sc.seed == 0  # no randomness used: seed 0


def test_fault_menu_specs_parse() -> None:
    from baliza.sim import FaultSet

    for tpl in FAULT_MENU.values():
        v = None if tpl.value is None else tpl.value.hi
        spec = tpl.spec(tpl.sensors[0], v, 1.5, 3.25)
        (fault,) = FaultSet.parse(spec).faults
        assert fault.t0 == 1.5 and fault.t1 == 3.25


def test_every_preset_builds_for_every_shipped_table() -> None:
    from baliza.rules import bundled_tables

    for name in bundled_tables():
        for preset in PRESETS:
            assert isinstance(preset_space(preset, load(name)), SearchSpace)


# -- properties ------------------------------------------------------------------------


def test_refusal_bound_is_the_s_of_eq5_at_rmin(corrected: Table) -> None:
    judge = PropertyJudge(corrected)
    c = corrected.constants
    h = c["W"] + 65
    assert judge.needed_gap(65) == pytest.approx(math.sqrt(4 * c["R_min"] * h - h * h))
    assert judge.refusal_margin == pytest.approx(c["s"] + 30)
    assert judge.effective_layout(Scenario(65.0, 760.0)) == (65.0, 760.0)
    need = judge.needed_gap(65) + judge.refusal_margin
    assert 760 < need < 950
    # lenient towards a refusal: offsets widen d, rotated parked cars shorten p
    d_eff, p_eff = judge.effective_layout(Scenario(65.0, 900.0, world={
        "start_lateral": 5.0, "start_heading": 0.01, "front_misalign": (-4.0, 0.02)}))
    assert d_eff > 65.0 + 5.0 + 4.0 and p_eff < 900.0


def test_judge_classifies_outcomes(corrected: Table, paper: Table) -> None:
    judge = PropertyJudge(paper)
    ok = simulate(paper, Scenario(65.0, 700.0), record=False)  # refused, too small
    j = judge.judge(Scenario(65.0, 700.0), ok)
    assert not j.accepted and j.violations == () and j.robustness["refusal-sound"] > 0
    parked = simulate(paper, Scenario(65.0, 900.0), record=False)
    j = judge.judge(Scenario(65.0, 900.0), parked)
    assert j.accepted and [v.property for v in j.violations] == ["acceptance"]
    assert "aligned" in j.violations[0].message and j.robustness["acceptance"] < 0
    # a refusal margin of -1000 mm makes every refusal unsound
    strict = PropertyJudge(paper, refusal_margin=-1000.0)
    j = strict.judge(Scenario(65.0, 700.0), ok)
    assert [v.property for v in j.violations] == ["refusal-sound"]


# -- search ------------------------------------------------------------------------------


def test_search_is_deterministic(corrected: Table) -> None:
    sp = preset_space("paper", corrected)
    a = search(corrected, "corrected", sp, budget=6, seed=3, method="hypothesis")
    b = search(corrected, "corrected", sp, budget=6, seed=3, method="hypothesis")
    assert a.to_json()["outcomes"] == b.to_json()["outcomes"]
    seen: list[list[str]] = [[], []]
    for k, method in enumerate(["random", "random"]):
        search(corrected, "corrected", sp, budget=4, seed=5, method=method,
               on_eval=lambda ev, k=k: seen[k].append(ev.scenario.replay_command("c")))
    assert seen[0] == seen[1] and len(seen[0]) == 4


def test_time_budget_stops_the_search(corrected: Table) -> None:
    sp = preset_space("paper", corrected)
    r = search(corrected, "corrected", sp, budget=None, time_s=0.5, method="random")
    assert r.stopped_by == "time" and r.counterexample is None and 1 <= r.examples <= 5


def test_database_directory_replays_the_counterexample_first(tmp_path: Path) -> None:
    table = load(DEFECT)
    # a space where the collision region is not at the simplest point
    sp = preset_space("paper", table).with_ranges({"p": [800, 960], "d": [60, 104]}, table)
    db = str(tmp_path / "db")
    first = search(table, DEFECT, sp, budget=30, shrink_budget=5, db=db,
                   properties=["no-collision"])
    assert first.counterexample is not None and first.counterexample.found_at > 1
    assert any((tmp_path / "db").iterdir())
    again = search(table, DEFECT, sp, budget=30, shrink_budget=0, db=db, seed=99,
                   properties=["no-collision"])
    assert again.counterexample is not None and again.counterexample.found_at == 1


# -- CLI and replay ------------------------------------------------------------------------


def test_cli_no_counterexample_says_what_was_searched(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["search", "corrected", "--budget", "4", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["counterexample"] is None and data["examples"] == 4
    assert data["method"] == "hypothesis" and data["space"]["preset"] == "paper"
    assert data["property"] == ["no-collision", "no-controller-error", "no-timeout",
                                "acceptance", "refusal-sound"]
    assert main(["search", "corrected", "--budget", "3", "--method", "random"]) == 0
    out = capsys.readouterr().out
    assert "3 simulations" in out and "no counterexample found" in out
    assert "d in [39, 104] mm" in out


def test_cli_counterexample_report_plot_and_replay(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fig = tmp_path / "cex.png"
    code = main(["search", DEFECT, "--budget", "10", "--shrink-budget", "3", "--json",
                 "--plot", str(fig), "--property", "no-collision"])
    assert code == 1
    data = json.loads(capsys.readouterr().out)
    cex = data["counterexample"]
    assert cex["property"] == "no-collision" and data["property"] == ["no-collision"]
    rep = cex["report"]
    assert [r["rule"] for r in rep["rules_fired"]][:4] == ["S1.gap-start", "S1.gap-found",
                                                           "S2.stop", "S3.go"]
    assert rep["impact"]["state"] in ("ARC1", "ARC2")
    assert rep["impact"]["vehicle_shape"].startswith("POLYGON")
    assert fig.exists() and fig.stat().st_size > 1000
    # the replay command, run as a separate process, reproduces the final pose exactly
    argv = shlex.split(cex["replay"])
    proc = subprocess.run([sys.executable, "-m", "baliza", *argv[1:], "--json"],
                          capture_output=True, text=True, cwd=ROOT, check=True)
    replayed = json.loads(proc.stdout)
    assert replayed["final_pose"] == cex["outcome"]["final_pose"]
    assert replayed["collision"] == cex["outcome"]["collision"]


def test_text_report_lists_rules_impact_and_replay(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["search", DEFECT, "--budget", "5", "--shrink-budget", "2"]) == 1
    out = capsys.readouterr().out
    assert "COUNTEREXAMPLE: no-collision violated" in out
    assert "S3.go" in out and "impact:" in out and "contact: vehicle with" in out
    assert "replay:  baliza sim " in out


def test_noisy_faulty_counterexample_replays_bit_for_bit(
        corrected: Table, capsys: pytest.CaptureFixture[str]) -> None:
    sp = preset_space("faults", corrected)
    vals = sp.decode([0.3, 0.6, 0.2, 0.7, 0.4, 0.9, 0.1, 0.8, 0.35, 0.65, 0.9, 0.123,
                      0.8, 0.5, 0.5, 0.7, 0.1, 0.3])
    sc = sp.scenario(vals)
    assert sc.noise and sc.faults and sc.world
    out = simulate(corrected, sc, record=True)
    assert fired_rules(out)[0]["rule"] == "S1.gap-start"
    assert main([*shlex.split(sc.replay_command("corrected"))[1:], "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["final_pose"] == out.to_json()["final_pose"]
    assert data["outcome"] == out.kind


def test_refusal_bound_agrees_with_the_geometry_module(paper: Table) -> None:
    geometry = pytest.importorskip("baliza.verify.geometry")
    boundary = geometry.feasibility_boundary(paper, [65.0])
    assert PropertyJudge(paper).needed_gap(65.0) == pytest.approx(float(boundary.p_star[0]),
                                                                 abs=1e-3)
