"""Command files (manual mode) and the figures."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from baliza.sim import ScenarioError, ScriptedController, World, load_commands, run
from baliza.sim.plot import eq5_circles, plot_sensors, plot_trajectory


def test_load_commands(tmp_path: Path) -> None:
    f = tmp_path / "cmd.csv"
    f.write_text("# manual drive\nt,speed,steer_deg\n0,100,0\n\n1.5,-50,30\n3,0,0\n")
    rows = load_commands(f)
    assert [(r.t, r.speed) for r in rows] == [(0.0, 100.0), (1.5, -50.0), (3.0, 0.0)]
    assert rows[1].steer == pytest.approx(math.radians(30))
    assert load_commands("x.csv", text="speed,t,steer\n5,0,0.1\n")[0].steer == 0.1


@pytest.mark.parametrize(
    ("text", "line", "needle"),
    [
        ("", None, "empty"),
        ("a,b,c\n1,2,3\n", 1, "header"),
        ("t,speed,steer\n0,1,2\n0,1,2\n", 3, "does not increase"),
        ("t,speed,steer\n0,fast,2\n", 2, "not a number"),
        ("t,speed,steer\n0,1\n", 2, "columns"),
        ("t,speed,steer\n0,nan,0\n", 2, "finite"),
        ("t,speed,steer\n", None, "no command rows"),
    ],
)
def test_bad_command_files(text: str, line: int | None, needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        load_commands("cmd.csv", text=text)
    assert err.value.line == line
    assert needle in str(err.value)
    assert str(err.value).startswith("cmd.csv")


def test_scripted_controller_replays_with_hold() -> None:
    c = ScriptedController([(0.5, 10.0, 0.1), (1.0, -5.0, 0.0)], finish_at=2.0)
    assert c.step({}, 0.0).speed == 0.0 and c.state == "IDLE"
    cmd = c.step({}, 0.5)
    assert (cmd.speed, cmd.steer, c.last_transition, c.state) == (10.0, 0.1, "row1", "SCRIPT")
    c.step({}, 0.7)
    assert c.last_transition is None
    assert c.step({}, 1.2).speed == -5.0 and c.last_transition == "row2"
    c.step({}, 2.0)
    assert c.finished and c.state == "DONE"
    c.reset()
    assert not c.finished and c.state == "IDLE"
    with pytest.raises(ValueError):
        ScriptedController([(1.0, 0, 0), (1.0, 0, 0)])


def test_manual_mode_closed_loop_distance(paper_world: World) -> None:
    c = ScriptedController([(0.0, 100.0, 0.0), (1.0, -50.0, 0.0)], finish_at=3.0)
    out = run(c, paper_world, noise=False)
    assert out.kind == "parked"
    # 100 mm forward, then 2 s at -50 mm/s: back to the start x
    assert out.final_pose.x == pytest.approx(paper_world.start.x)
    assert out.trace is not None
    assert out.trace.readings["odometer"][-1] == pytest.approx(0.0, abs=1.0)
    assert max(out.trace.readings["odometer"]) == pytest.approx(100.0, abs=1.0)


def test_eq5_circles_hand_values() -> None:
    W, d, p = 260.0, 65.0, 900.0
    eq = eq5_circles((0.0, 0.0), W, d, p)
    R = (325.0**2 + 900.0**2) / (4 * 325.0)
    assert eq.R == pytest.approx(R)
    assert eq.O_I == pytest.approx((0.0, -R))
    assert eq.O_F == pytest.approx((-900.0, -(3 * 325.0**2 - 900.0**2) / (4 * 325.0)))
    assert eq.F == pytest.approx((-900.0, -325.0))
    # M lies on both circles
    assert math.dist(eq.M, eq.O_I) == pytest.approx(R)
    assert math.dist(eq.M, eq.O_F) == pytest.approx(R)


def test_plots_write_png_and_svg(tmp_path: Path, paper_world: World) -> None:
    c = ScriptedController([(0.0, 200.0, 0.0), (4.0, -60.0, -0.4)], finish_at=6.0)
    out = run(c, paper_world, noise=True, seed=2)
    png = plot_trajectory(out, paper_world, tmp_path / "traj.png", beams_at=[1.0, 4.5])
    svg = plot_trajectory(out, paper_world, tmp_path / "traj.svg", circles_from=None)
    sens = plot_sensors(out, tmp_path / "sub" / "sensors.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:500]
    assert sens.stat().st_size > 10_000
    with pytest.raises(ValueError, match="must end in"):
        plot_sensors(out, tmp_path / "x.jpg")


def test_import_sim_loads_no_matplotlib() -> None:
    import subprocess
    import sys

    code = "import sys, sim; assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_keyboard_controller_with_fake_keys(paper_world: World) -> None:
    import curses

    from baliza.sim.keyboard import KeyboardController

    script = {0.0: [curses.KEY_UP, curses.KEY_UP, curses.KEY_LEFT], 1.0: [ord(" ")],
              1.5: [ord("p")]}
    pending: list[int] = []
    clock = {"t": 0.0}

    def getch() -> int:
        return pending.pop(0) if pending else -1

    def on_tick(readings: object, t: float, cmd: object) -> None:
        clock["t"] = t

    class Keys(KeyboardController):
        def step(self, readings, t):  # type: ignore[no-untyped-def]
            for tk, keys in script.items():
                if abs(t - tk) < 1e-9:
                    pending.extend(keys)
            return super().step(readings, t)

    c = Keys(getch, on_tick=on_tick)
    out = run(c, paper_world, noise=False)
    assert out.kind == "parked" and out.time_s == pytest.approx(1.5)
    assert out.trace is not None
    assert out.trace.cmd_speed[0] == 50.0
    assert out.trace.cmd_steer[0] == pytest.approx(math.radians(5))
    assert "finish" == out.last_transition
    quit_keys = [ord("q")]
    out = run(KeyboardController(lambda: quit_keys.pop() if quit_keys else -1), paper_world)
    assert out.kind == "controller_error" and out.error is not None
    assert "aborted by user" in out.error
