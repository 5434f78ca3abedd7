"""The command-file reader of manual mode: what ``manual --help`` documents, every bad row."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest

from baliza.sim import ScenarioError, VehicleParams, load_commands
from baliza.sim.errors import ScenarioErrors
from baliza.sim.manual import COMMAND_FILE_FORMAT

VEH = VehicleParams()  # v_max 500 mm/s, theta_max 30 deg


def _example() -> str:
    """The example file of the help text."""
    return textwrap.dedent(COMMAND_FILE_FORMAT.split("Example:\n", 1)[1]) + "\n"


def test_the_help_example_reads_as_documented() -> None:
    rows = load_commands("ex.csv", text=_example(), vehicle=VEH)
    assert [(r.t, r.speed) for r in rows] == [(0, 100), (6.5, -50), (9, -50), (12, 0)]
    assert rows[1].steer == pytest.approx(math.radians(-30))
    assert rows[2].steer == pytest.approx(0.2)  # an explicit unit beats the column's


@pytest.mark.parametrize("header", ["t,speed,steer", "time_s,speed_mm_s,steer_rad",
                                    "TIME, Speed, steer", "steer,t,speed"])
def test_header_names(header: str) -> None:
    cols = [c.strip().lower() for c in header.split(",")]
    values = {"t": "1.5", "time_s": "1.5", "time": "1.5", "speed": "-50", "speed_mm_s": "-50",
              "steer": "0.25", "steer_rad": "0.25"}
    text = f"{header}\n" + ",".join(values[c] for c in cols) + "\n"
    (row,) = load_commands("h.csv", text=text)
    assert (row.t, row.speed, row.steer) == (1.5, -50.0, 0.25)


def test_no_header_units_comments_quotes_and_bom(tmp_path: Path) -> None:
    f = tmp_path / "c.csv"
    f.write_bytes("\ufeff# drive\n0, 100 mm/s, 10 deg   # forward\n"
                  '500 ms,"-0.05 m/s",-0.1rad\n\n3 s,0,0\n'.encode())
    rows = load_commands(f, vehicle=VEH)
    assert [r.t for r in rows] == [0.0, 0.5, 3.0]
    assert rows[0].steer == pytest.approx(math.radians(10)) and rows[1].speed == -50.0
    assert rows[1].steer == -0.1


def test_every_bad_row_is_reported_with_its_line_column_and_row() -> None:
    text = ("t,speed,steer\n"
            "0,100,0\n"          # row 1 ok
            "1,abc,0\n"          # row 2: not a number
            "0.5,900,40 deg\n"   # row 3: time, speed, steer all bad
            "2,-50,10 km\n"      # row 4: unit
            "3,1\n"              # row 5: cells
            "4,0,1e999\n")       # row 6: not finite
    with pytest.raises(ScenarioErrors) as err:
        load_commands("cmd.csv", text=text, vehicle=VEH)
    found = [(e.line, e.col, e.message) for e in err.value.errors]
    assert [(line, col) for line, col, _ in found] == [
        (3, 3), (4, 1), (4, 5), (4, 9), (5, 7), (6, None), (7, 5)]
    msgs = [m for _, _, m in found]
    assert msgs[0].startswith("row 2: speed 'abc' is not a number")
    assert "row 3: time 0.5 s does not increase" in msgs[1]
    assert "row 3: speed 900 mm/s is beyond the vehicle's v_max = 500 mm/s" in msgs[2]
    assert "row 3: steer" in msgs[3] and "theta_max = 0.523599 rad (30 deg)" in msgs[3]
    assert "unit 'km'" in msgs[4] and "row 5: expected 3 columns, got 2" in msgs[5]
    assert "row 6" in msgs[6] and "not finite" in msgs[6]
    # one line per problem, file:line:col first
    lines = str(err.value).splitlines()
    assert len(lines) == 7 and lines[0].startswith("cmd.csv:3:3: row 2:")
    assert isinstance(err.value, ScenarioError) and err.value.line == 3


def test_limits_are_the_given_vehicles() -> None:
    slow = VehicleParams(v_max=200.0, theta_max=math.radians(20))
    text = "0,300,0\n1,-200,20 deg\n2,0,-21 deg\n"
    with pytest.raises(ScenarioErrors) as err:
        load_commands("c.csv", text=text, vehicle=slow)
    assert [e.line for e in err.value.errors] == [1, 3]
    assert "v_max = 200 mm/s" in err.value.errors[0].message
    assert "(20 deg)" in err.value.errors[1].message
    assert len(load_commands("c.csv", text=text)) == 3  # no vehicle: no bounds


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("t,speed,steer,extra\n0,0,0,0\n", "unknown column 'extra'"),
        ("t,speed,steer,steer_deg\n0,0,0,0\n", "repeats the steer column"),
        ("t,speed\n0,0\n", "no steer column"),
        ('0,"1,0\n', "unterminated quote"),
        ("0,1,2\n", None),
    ],
)
def test_header_and_cell_problems(text: str, needle: str | None) -> None:
    if needle is None:
        assert load_commands("c.csv", text=text)[0].steer == 2.0
        return
    with pytest.raises(ScenarioErrors, match=needle):
        load_commands("c.csv", text=text)


def test_unreadable_files(tmp_path: Path) -> None:
    f = tmp_path / "latin1.csv"
    f.write_bytes(b"0,0,0\n1,0,0 \xb0\n")
    with pytest.raises(ScenarioError, match="not UTF-8") as err:
        load_commands(f)
    assert err.value.line == 2
    with pytest.raises(ScenarioError, match="cannot read"):
        load_commands(tmp_path / "missing.csv")
    (tmp_path / "comments.csv").write_text("# nothing\n\n")
    with pytest.raises(ScenarioError, match="empty"):
        load_commands(tmp_path / "comments.csv")
