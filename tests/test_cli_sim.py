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


# -- total inputs: command files, fault specs, scenario files ----------------------------


def test_manual_lists_every_bad_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cmds = tmp_path / "drive.csv"
    cmds.write_text("t,speed,steer\n0,100,0\n1,abc,0\n0.5,900,40 deg\n2,-50,10 km\n3,1\n")
    assert main(["manual", str(cmds), "--d", "65", "--p", "900"]) == 2
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert captured.out == ""  # nothing ran
    assert err[:6] == [
        f"{cmds}:3:3: row 2: speed 'abc' is not a number (optionally followed by 'mm/s' or "
        "'m/s')",
        f"{cmds}:4:1: row 3: time 0.5 s does not increase (the row before holds from 1 s)",
        f"{cmds}:4:5: row 3: speed 900 mm/s is beyond the vehicle's v_max = 500 mm/s",
        f"{cmds}:4:9: row 3: steer 0.698132 rad (40 deg) is beyond the vehicle's theta_max = "
        "0.523599 rad (30 deg)",
        f"{cmds}:5:7: row 4: steer '10 km': unit 'km' is not 'rad' or 'deg'",
        f"{cmds}:6: row 5: expected 3 columns, got 2",
    ]
    assert err[6] == f"baliza manual: error: {cmds}: 6 problems; nothing was run"


def test_manual_limits_are_the_scenario_vehicles(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text("vehicle: {v_max: 200, theta_max: 20 deg}\npaper: {d: 65, p: 900}\n")
    cmds = tmp_path / "drive.csv"
    cmds.write_text("0,300,0\n1,100,25 deg\n")
    assert main(["manual", str(cmds), "--scenario", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "v_max = 200 mm/s" in err and "theta_max = 0.349066 rad (20 deg)" in err
    cmds.write_text("0,300,0\n")
    assert main(["manual", str(cmds), "--d", "65", "--p", "900", "--t-max", "0.1"]) == 0


def test_manual_help_documents_what_the_reader_takes(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["manual", "--help"]) == 0
    help_text = capsys.readouterr().out
    for word in ("time_s", "speed_mm_s", "steer_rad", "steer_deg", "'-10 deg'", "v_max",
                 "theta_max", "Every bad row"):
        assert word in help_text, word
    # the example of the help, and the header the old help documented, both run
    example = help_text.split("Example:\n", 1)[1].split("\n\n", 1)[0]
    cmds = tmp_path / "example.csv"
    cmds.write_text("\n".join(line.strip() for line in example.splitlines()) + "\n")
    argv = ["manual", str(cmds), "--d", "65", "--p", "900", "--t-max", "1", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["outcome"] == "timeout"
    cmds.write_text("time_s,speed_mm_s,steer_rad\n0,100,0\n0.5,100,10 deg\n")
    assert main(argv) == 0


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("heading-bias=2deg", "did you mean 'heading:bias=2deg'?"),
        ("SF1:bias=1e999", "is not finite"),
        ("SF1:dropout@1e999", "must be finite"),
        ("SF1:dropuot", "did you mean 'dropout'?"),
    ],
)
def test_sim_fault_errors(spec: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "paper", "--d", "65", "--p", "900", "--fault", spec]) == 2
    err = capsys.readouterr().err
    assert err.startswith("baliza sim: error: --fault: bad fault spec") and message in err


def test_scenario_faults_are_injected_like_fault_options(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with_faults, plain = tmp_path / "f.yaml", tmp_path / "p.yaml"
    with_faults.write_text("paper: {d: 65, p: 900}\n"
                           "faults: ['SR3:stuck=1000', 'heading:bias=3deg@16-']\n")
    plain.write_text("paper: {d: 65, p: 900}\n")
    runs = []
    for argv in (["--scenario", str(with_faults)], ["--scenario", str(plain)],
                 ["--scenario", str(plain), "--fault", "SR3:stuck=1000",
                  "--fault", "heading:bias=3deg@16-"]):
        assert main(["sim", "paper", *argv, "--json"]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    assert runs[0] == runs[2] and runs[0] != runs[1]


def test_sim_bad_scenario_numbers_and_nesting(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "s.yaml"
    for text, where in [("paper: {d: 65, p: 900}\nadd: " + "[" * 400 + "]" * 400 + "\n", ":2:"),
                        ("paper: {d: 65, p: .inf}\n", ":1:16:"),
                        ("paper: {d: 65, p: 900}\nfaults: [SF1:bias=1e999]\n", ":2:10:")]:
        bad.write_text(text)
        assert main(["sim", "paper", "--scenario", str(bad)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"{bad}{where}") and "Traceback" not in err


def test_sim_help_lists_the_fault_vocabulary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--help"]) == 0
    out = capsys.readouterr().out
    for word in ("SENSOR:KIND[=VALUE][@T0-T1]", "dropout", "stuck[=V]", "spike=P", "bias=V",
                 "drift=V", "latency=T", "deg", "ms"):
        assert word in out, word
