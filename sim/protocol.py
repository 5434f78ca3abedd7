"""The small protocol through which the simulator drives any controller.

``sim`` knows no rule table. A controller receives sensor readings once per
controller tick and answers with a speed and a steering command.

Readings (keys of the mapping passed to :meth:`Controller.step`):

``SF1, SF2, SF3, SR1, SR2, SR3``
    Laser ranges [mm] of the six named beams; ``NO_RETURN`` (NaN) when the
    beam has no return (out of range, dropout). NaN never compares true, so a
    controller cannot mistake it for free space nor for an obstacle.
``heading``
    Compass heading [rad], wrapped to (-pi, pi], counter-clockwise from +x.
``odometer``
    Signed travelled distance of the rear axle [mm] from the encoders
    (grows driving forward, shrinks reversing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

NO_RETURN: float = math.nan
"""The reading of a beam without return [mm]."""

BEAMS: tuple[str, ...] = ("SF1", "SF2", "SF3", "SR1", "SR2", "SR3")
READING_KEYS: tuple[str, ...] = (*BEAMS, "heading", "odometer")


@dataclass(frozen=True)
class Command:
    """Actuator command of one controller tick.

    Attributes
    ----------
    speed : float
        Longitudinal speed of the rear axle [mm/s]; negative reverses.
    steer : float
        Virtual front-wheel steering angle [rad]; positive turns left.
    """

    speed: float
    steer: float


class CommandLike(Protocol):
    """Anything with a speed [mm/s] and a steering angle [rad] (e.g. :class:`Command`)."""

    @property
    def speed(self) -> float: ...

    @property
    def steer(self) -> float: ...


@runtime_checkable
class Controller(Protocol):
    """What the closed loop needs of a controller."""

    @property
    def state(self) -> str:
        """Name of the current control state (for traces and outcomes)."""
        ...

    @property
    def finished(self) -> bool:
        """True once the controller is in a final state (maneuver over)."""
        ...

    @property
    def last_transition(self) -> str | None:
        """Id of the transition fired on the last tick, if any."""
        ...

    def reset(self) -> None:
        """Return to the initial state and initial register values."""
        ...

    def step(self, readings: Mapping[str, float], t: float) -> CommandLike:
        """Advance one tick at simulated time ``t`` [s] and return the command."""
        ...
