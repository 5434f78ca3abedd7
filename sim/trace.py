"""Per-step trace of a closed-loop run (numpy arrays plus lists of names)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from baliza.sim.protocol import READING_KEYS

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Trace:
    """Everything that happened, one row per simulator step.

    Row ``k`` holds the state at time ``t[k]``: the pose then, the readings
    the controller last received (held between controller ticks), the state
    and command the controller produced at that time (held likewise), the
    command actually applied during ``[t[k], t[k] + dt)`` after the actuator
    limits, and the transition fired at ``t[k]`` (``None`` if none or no tick).

    Attributes
    ----------
    t : ndarray
        Times [s].
    x, y : ndarray
        Rear-axle positions [mm].
    phi : ndarray
        Headings [rad] (continuous).
    cmd_speed, cmd_steer : ndarray
        Controller command [mm/s], [rad].
    speed, steer : ndarray
        Applied command [mm/s], [rad].
    readings : dict of str to ndarray
        Controller inputs per key of :data:`sim.protocol.READING_KEYS`.
    true_ranges : dict of str to ndarray
        Noise-free beam ranges at the last scan [mm] (inf: nothing in the way).
    tick : ndarray of bool
        Whether the controller ran at this step.
    state : list of str
        Controller state after the step.
    transition : list of str or None
        Transition fired at this step.
    """

    t: FloatArray
    x: FloatArray
    y: FloatArray
    phi: FloatArray
    cmd_speed: FloatArray
    cmd_steer: FloatArray
    speed: FloatArray
    steer: FloatArray
    readings: dict[str, FloatArray]
    true_ranges: dict[str, FloatArray]
    tick: NDArray[np.bool_]
    state: list[str]
    transition: list[str | None]

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass
class TraceRecorder:
    """Accumulates trace rows cheaply (Python lists) and freezes them into a :class:`Trace`."""

    beams: tuple[str, ...]
    _rows: list[tuple[float, ...]] = field(default_factory=list)
    _readings: list[tuple[float, ...]] = field(default_factory=list)
    _true: list[tuple[float, ...]] = field(default_factory=list)
    _tick: list[bool] = field(default_factory=list)
    _state: list[str] = field(default_factory=list)
    _transition: list[str | None] = field(default_factory=list)

    def add(
        self,
        row: tuple[float, ...],
        readings: tuple[float, ...],
        true_ranges: tuple[float, ...],
        tick: bool,
        state: str,
        transition: str | None,
    ) -> None:
        """Append one row: ``row = (t, x, y, phi, cmd_speed, cmd_steer, speed, steer)``."""
        self._rows.append(row)
        self._readings.append(readings)
        self._true.append(true_ranges)
        self._tick.append(tick)
        self._state.append(state)
        self._transition.append(transition)

    def freeze(self) -> Trace:
        """The recorded rows as a :class:`Trace`."""
        n = len(self._rows)
        rows = np.asarray(self._rows, dtype=float).reshape(n, 8)
        rd = np.asarray(self._readings, dtype=float).reshape(n, len(READING_KEYS))
        tr = np.asarray(self._true, dtype=float).reshape(n, len(self.beams))
        return Trace(
            t=rows[:, 0].copy(),
            x=rows[:, 1].copy(),
            y=rows[:, 2].copy(),
            phi=rows[:, 3].copy(),
            cmd_speed=rows[:, 4].copy(),
            cmd_steer=rows[:, 5].copy(),
            speed=rows[:, 6].copy(),
            steer=rows[:, 7].copy(),
            readings={k: rd[:, i].copy() for i, k in enumerate(READING_KEYS)},
            true_ranges={k: tr[:, i].copy() for i, k in enumerate(self.beams)},
            tick=np.asarray(self._tick, dtype=bool),
            state=list(self._state),
            transition=list(self._transition),
        )
