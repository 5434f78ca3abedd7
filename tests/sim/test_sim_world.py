"""Paper layout geometry, world edits, scenario files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from baliza.sim import Pose, ScenarioError, VehicleParams, World, load_scenario, scenario_from_text

W, L, B = 260.0, 480.0, 65.0


def test_paper_layout(paper_world: World) -> None:
    rear = paper_world.obstacle("rear_car").polygon.bounds
    front = paper_world.obstacle("front_car").polygon.bounds
    kerb = paper_world.obstacle("kerb").polygon.bounds
    assert rear == pytest.approx((-900 - L, -(W + 65) - W / 2, -900, -W / 2 - 65))
    assert front == pytest.approx((0, -(W + 65) - W / 2, L, -W / 2 - 65))
    assert kerb[3] == pytest.approx(-(W + 65) - W / 2 - 50)
    s = paper_world.start
    assert (s.y, s.phi) == (0.0, 0.0)
    assert s.x + (L - B) == pytest.approx(-900 - L + L / 2)  # front bumper mid rear car
    assert paper_world.x_end == pytest.approx(2 * L)
    assert paper_world.layout is not None and paper_world.layout.row_y == -(W + 65)


def test_paper_misalignment_and_options() -> None:
    w = World.paper(65, 900, rear_misalign=(10.0, math.radians(5)), front_misalign=(-5.0, 0.0),
                    start_offset=-100.0, x_end=3000.0, kerb=False)
    assert "kerb" not in w.names
    assert w.obstacle("rear_car").polygon.centroid.y == pytest.approx(-(W + 65) + 10)
    assert w.obstacle("front_car").polygon.bounds[3] == pytest.approx(-W / 2 - 65 - 5)
    assert w.start.x + (L - B) == pytest.approx(-900 - L - 100)
    assert w.x_end == 3000.0
    with pytest.raises(ValueError):
        World.paper(65, -1)


def test_world_edits(paper_world: World) -> None:
    w = paper_world.without("front_car")
    assert w.names == ("rear_car", "kerb") and w.layout is None
    with pytest.raises(KeyError):
        paper_world.without("nope")
    with pytest.raises(ValueError, match="duplicate"):
        paper_world.with_obstacles(paper_world.obstacle("kerb"))


GOOD = """\
paper: {d: 65, p: 900, kerb_gap: 40}
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 28 deg}
remove: [front_car]
place:
  rear_car: {x: -1140, y: -330, heading: 2 deg}
add:
  - {name: car3, type: vehicle, x: 240, y: -325}
  - {name: cone, type: circle, x: 100, y: -250, r: 20}
  - {name: box1, type: box, x: 0, y: -800, length: 300, width: 100, heading: 0.1}
  - name: wedge
    type: polygon
    points: [[2000, -700], [2900, -700], [2900, -720]]
start: {x: -1600, y: 10, heading: -1 deg}
x_end: 1500
"""


def test_scenario_file(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(GOOD)
    w = load_scenario(f)
    assert w.names == ("rear_car", "kerb", "car3", "cone", "box1", "wedge")
    assert w.vehicle.theta_max == pytest.approx(math.radians(28))
    assert w.start == Pose(-1600.0, 10.0, math.radians(-1))
    assert w.x_end == 1500.0
    rc = w.obstacle("rear_car").polygon
    assert (rc.centroid.x, rc.centroid.y) == pytest.approx((-1140, -330))
    assert rc.area == pytest.approx(L * W)
    assert w.obstacle("cone").polygon.area == pytest.approx(math.pi * 400, rel=0.01)
    assert w.layout is None  # front_car removed: no gap metrics


def test_scenario_json_without_paper() -> None:
    w = scenario_from_text('{"start": {"x": 0, "y": 0}, '
                           '"add": [{"name": "k", "type": "kerb", "y": -300}]}')
    assert w.names == ("k",) and w.start == Pose(0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("text", "line", "needle"),
    [
        ("paper: {d: 65, p: 900}\nbogus: 1\n", 2, "unknown key 'bogus'"),
        ("paper: {d: 65, p: -9}\n", 1, "must be > 0"),
        ("paper: {d: 65, p: 900}\nadd:\n  - {name: a, type: blob}\n", 3, "type must be"),
        ("paper: {d: 65, p: 900}\nadd:\n  - {type: circle, x: 0, y: 0, r: 1}\n", 3, "name"),
        ("paper: {d: 65, p: 900}\nadd:\n  - {name: c, type: circle, x: 0, y: 0, r: yes}\n", 3,
         "must be a number"),
        ("paper: {d: 65, p: 900}\nadd:\n  - name: kerb\n    type: circle\n    x: 0\n    y: 0\n"
         "    r: 1\n", 3, "duplicate obstacle name"),
        ("paper: {d: 65, p: 900}\nadd:\n  - name: bow\n    type: polygon\n"
         "    points: [[0, 0], [1, 1], [1, 0], [0, 1]]\n", 5, "invalid"),
        ("paper: {d: 65, p: 900}\nremove: [ghost]\n", 2, "no obstacle named 'ghost'"),
        ("paper: {d: 65, p: 900}\nstart: {x: 0, y: 0, heading: 30 grad}\n", 2, "cannot read angle"),
        ("paper: {d: 65, p: 900}\nx_end: -5000\n", 1, "x_end"),
        ("add: []\n", 1, "needs 'start'"),
        ("paper: {d: 65, p: 900\n", 2, "YAML error"),
        ("paper: {d: 65, p: 900}\npaper: {d: 1, p: 2}\n", 2, "YAML error"),
        ("vehicle: {W: 260, l: 900}\npaper: {d: 65, p: 900}\n", 1, "must not exceed"),
    ],
)
def test_scenario_errors_point_at_the_line(text: str, line: int, needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        scenario_from_text(text, file="bad.yaml")
    assert err.value.line == line
    assert needle in str(err.value)
    assert str(err.value).startswith(f"bad.yaml:{line}:")


def test_scenario_unreadable(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(f)


def test_vehicle_from_scenario_is_used_for_paper() -> None:
    w = scenario_from_text("vehicle: {W: 200, L: 400}\npaper: {d: 50, p: 800}\n")
    assert w.vehicle == VehicleParams(W=200, L=400)
    assert w.obstacle("front_car").polygon.bounds == pytest.approx((0, -350, 400, -150))


@pytest.mark.parametrize(
    "text, message",
    [
        ("paper: {d: 65, p: 900}\nx_end: !!python/object/apply:os.system ['true']\n", "tag"),
        ("paper: &p {d: 65, p: 900}\nplace: *p\n", "anchors and aliases"),
    ],
)
def test_scenario_refuses_tags_and_aliases(text: str, message: str) -> None:
    from baliza.sim.errors import ScenarioError
    from baliza.sim.scenario import scenario_from_text

    with pytest.raises(ScenarioError, match=message):
        scenario_from_text(text, file="s.yaml")
