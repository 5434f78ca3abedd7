"""Interactive manual mode: drive the simulated car from the keyboard (curses).

:class:`KeyboardController` is a plain :class:`sim.protocol.Controller` whose
commands come from a key source (any ``getch()`` returning a key code or -1),
so it is testable without a terminal. :func:`drive_interactive` wires it to a
curses screen, paces the simulation to wall-clock time and shows the
readings; it returns the run's :class:`sim.loop.Outcome` like any run.

Keys: Up/Down (or w/s) change the speed by ``speed_step`` [mm/s], Left/Right
(or a/d) the steering by ``steer_step`` [rad] (Left turns left), space stops
and centres the wheel, ``p`` declares the maneuver finished (the run ends
``parked``), ``q`` aborts (the run ends ``controller_error`` with the message
"aborted by user").
"""

from __future__ import annotations

import curses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

from baliza.sim.protocol import Command
from baliza.sim.vehicle import VehicleParams
from baliza.sim.world import World

_UP = {curses.KEY_UP, ord("w")}
_DOWN = {curses.KEY_DOWN, ord("s")}
_LEFT = {curses.KEY_LEFT, ord("a")}
_RIGHT = {curses.KEY_RIGHT, ord("d")}


class UserAbort(Exception):
    """Raised by :class:`KeyboardController` on ``q``; the run records it as an error."""


class KeyboardController:
    """Speed and steering from key presses.

    Parameters
    ----------
    getch : callable
        Returns the next key code, or -1 when no key is waiting.
    vehicle : VehicleParams, optional
        For the speed and steering bounds.
    speed_step : float
        Speed change per key press [mm/s].
    steer_step : float
        Steering change per key press [rad].
    on_tick : callable, optional
        Called as ``on_tick(readings, t, command)`` after every tick (display,
        pacing).
    """

    def __init__(
        self,
        getch: Callable[[], int],
        *,
        vehicle: VehicleParams | None = None,
        speed_step: float = 25.0,
        steer_step: float = math.radians(5.0),
        on_tick: Callable[[Mapping[str, float], float, Command], None] | None = None,
    ) -> None:
        self.getch = getch
        self.vehicle = vehicle if vehicle is not None else VehicleParams()
        self.speed_step = speed_step
        self.steer_step = steer_step
        self.on_tick = on_tick
        self.reset()

    def reset(self) -> None:
        """Stopped, wheel centred."""
        self.speed = 0.0
        self.steer = 0.0
        self._finished = False
        self._transition: str | None = None

    @property
    def state(self) -> str:
        """``MANUAL`` or ``DONE``."""
        return "DONE" if self._finished else "MANUAL"

    @property
    def finished(self) -> bool:
        """True after ``p``."""
        return self._finished

    @property
    def last_transition(self) -> str | None:
        """The last key action of this tick (``speed+``, ``steer-``, ...), if any."""
        return self._transition

    def step(self, readings: Mapping[str, float], t: float) -> Command:
        """Apply the waiting key presses and return the command."""
        self._transition = None
        vmax, thmax = self.vehicle.v_max, self.vehicle.theta_max
        while True:
            key = self.getch()
            if key == -1:
                break
            if key in _UP:
                self.speed, self._transition = min(self.speed + self.speed_step, vmax), "speed+"
            elif key in _DOWN:
                self.speed, self._transition = max(self.speed - self.speed_step, -vmax), "speed-"
            elif key in _LEFT:
                self.steer, self._transition = min(self.steer + self.steer_step, thmax), "steer+"
            elif key in _RIGHT:
                self.steer, self._transition = max(self.steer - self.steer_step, -thmax), "steer-"
            elif key == ord(" "):
                self.speed = self.steer = 0.0
                self._transition = "stop"
            elif key == ord("p"):
                self.speed = self.steer = 0.0
                self._finished = True
                self._transition = "finish"
            elif key == ord("q"):
                raise UserAbort("aborted by user")
        cmd = Command(self.speed, self.steer)
        if self.on_tick is not None:
            self.on_tick(readings, t, cmd)
        return cmd


def drive_interactive(world: World, **run_kwargs: Any) -> Any:
    """Drive in a curses terminal, paced to real time; returns the Outcome.

    Parameters
    ----------
    world : World
    **run_kwargs
        Passed to :func:`sim.loop.run` (``t_max`` defaults to 600 s).
    """
    from baliza.sim.loop import run

    def main(screen: Any) -> Any:
        curses.curs_set(0)
        screen.nodelay(True)
        screen.keypad(True)
        wall0 = time.monotonic()

        def show(readings: Mapping[str, float], t: float, cmd: Command) -> None:
            lag = t - (time.monotonic() - wall0)
            if lag > 0:
                time.sleep(lag)
            screen.erase()
            screen.addstr(0, 0, "arrows/wasd: drive  space: stop  p: parked  q: quit")
            screen.addstr(2, 0, f"t = {t:7.2f} s   speed {cmd.speed:7.1f} mm/s   "
                                f"steer {math.degrees(cmd.steer):6.1f} deg")
            for i, (k, v) in enumerate(readings.items()):
                shown = f"{math.degrees(v):8.1f} deg" if k == "heading" else f"{v:8.0f} mm"
                screen.addstr(4 + i, 0, f"{k:>9}: {shown}")
            screen.refresh()

        ctrl = KeyboardController(screen.getch, vehicle=run_kwargs.get("vehicle") or
                                  world.vehicle, on_tick=show)
        run_kwargs.setdefault("t_max", 600.0)
        return run(ctrl, world, **run_kwargs)

    return curses.wrapper(main)
