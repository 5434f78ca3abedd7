"""``baliza sim`` and ``baliza manual``: outcomes, JSON, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from baliza.main import main


def test_sim_json_has_the_documented_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "corrected", "--d", "65", "--p", "900", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["outcome"] == "parked"
    assert data["collision"] is None
    assert set(data["final"]) >= {"heading_deg", "lateral_mm", "gap_front_mm", "gap_rear_mm"}
    assert data["acceptance"]["passed"] is True
    assert set(data["acceptance"]["criteria"]) == {"aligned", "in-row", "centred",
                                                   "clear-front", "clear-rear"}
    assert data["states"][0] == "SEARCH" and data["states"][-1] == "PARKED"


def test_sim_text_names_transitions_and_replay(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "paper", "--d", "65", "--p", "700"]) == 0  # exit 0 whatever the outcome
    out = capsys.readouterr().out
    assert "outcome: refused" in out
    assert "S3.refuse" in out
    assert "replay:  baliza sim paper --d 65.0 --p 700.0 --seed 0" in out


def test_sim_collision_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the R_min check removed: the car starts the S in a gap too short for it
    text = Path("rules/tables/corrected.yaml").read_text()
    text = text.replace("when: R >= R_min", "when: true", 1)
    rules = tmp_path / "no-rmin.yaml"
    rules.write_text(text)
    assert main(["sim", str(rules), "--d", "39", "--p", "700", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["outcome"] == "collision"
    assert data["collision"]["obstacle"] in {"rear_car", "front_car", "kerb"}
    assert data["collision"]["state"] in {"ARC1", "ARC2"}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["sim", "paper", "--d", "65"], "give --d and --p"),
        (["sim", "paper", "--d", "nan", "--p", "900"], "finite"),
        (["sim", "paper", "--d", "65", "--p", "900", "--dt", "0"], "--dt: must be > 0"),
        (["sim", "paper", "--d", "65", "--p", "900", "--fault", "SF9:dropout"], "SF9"),
        (["sim", "paper", "--d", "65", "--p", "900", "--world", "bogus=1"], "KEY one of"),
        (["sim", "no-such-table", "--d", "65", "--p", "900"], "bundled tables"),
    ],
)
def test_sim_invalid_input_exits_2(argv: list[str], message: str,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_sim_bad_scenario_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "s.yaml"
    bad.write_text("paper: {d: 65, p: 900}\nadd:\n  - {name: x, type: blob}\n")
    assert main(["sim", "paper", "--scenario", str(bad)]) == 2
    assert "s.yaml:" in capsys.readouterr().err


def test_sim_writes_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png, svg = tmp_path / "traj.png", tmp_path / "sensors.svg"
    assert main(["sim", "corrected", "--d", "65", "--p", "900", "--plot", str(png),
                 "--sensors-plot", str(svg)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:500]


def test_manual_mode_drives_into_the_front_car(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    cmds = tmp_path / "drive.csv"
    # straight ahead at 200 mm/s, then steer right into the parked row
    cmds.write_text("t,speed,steer\n0,200,0\n6,200,-0.5\n")
    assert main(["manual", str(cmds), "--d", "65", "--p", "900", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["outcome"] == "collision"
    assert data["collision"]["obstacle"] == "front_car"


def test_manual_bad_command_file_exits_2(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    cmds = tmp_path / "drive.csv"
    cmds.write_text("t,speed,steer\n0,abc,0\n")
    assert main(["manual", str(cmds), "--d", "65", "--p", "900"]) == 2
    assert "drive.csv" in capsys.readouterr().err


def test_drive_needs_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    # pytest captures stdin/stdout, so there is no terminal: a clear usage error
    assert main(["drive", "--d", "65", "--p", "900"]) == 2
    assert "needs a terminal" in capsys.readouterr().err


def test_manual_mode_honours_start_offsets(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    cmds = tmp_path / "stand.csv"
    cmds.write_text("t,speed,steer\n0,0,0\n")
    argv = ["manual", str(cmds), "--d", "65", "--p", "900", "--t-max", "0.1", "--json"]
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)["final_pose"]
    assert main([*argv, "--world", "start_lateral=40", "--world", "start_heading=0.1"]) == 0
    moved = json.loads(capsys.readouterr().out)["final_pose"]
    assert moved["y_mm"] == pytest.approx(plain["y_mm"] + 40.0)
    assert moved["heading_deg"] == pytest.approx(plain["heading_deg"] + 5.729578, abs=1e-5)
