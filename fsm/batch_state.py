"""The per-lane state of the batch kernel and what one tick returns (see :mod:`fsm.batch`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from baliza.rules.model import OUTPUTS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Lane status codes.
RUNNING, FINAL, ERROR = 0, 1, 2

#: Fired-transition code of a tick without a transition.
NONE = -1


@dataclass
class BatchState:
    """Per-lane state of the kernel (mutable; arrays of length ``n``).

    Attributes
    ----------
    lane : ndarray of int
        Original lane ids (kept through :meth:`take`).
    state : ndarray of int
        Index into :attr:`BatchKernel.state_names` of each lane's state.
    registers : dict of str to ndarray
        Register values [register units].
    status : ndarray of int
        :data:`RUNNING`, :data:`FINAL` or :data:`ERROR`.
    error : ndarray of int
        Index into :attr:`BatchKernel.elements` of what failed (``-1``: nothing).
    tick : int
        Ticks stepped so far (the same for all lanes).
    events : list of tuple of ndarray
        ``(lane, tick, code)`` of every fired transition, appended per tick.
    cache, cached : ndarray
        Last values ``(2, n)`` of the outputs that are not constants and
        read no input (see :meth:`BatchKernel.step`), and whether they are
        those of the lane's current state and registers.
    """

    lane: IntArray
    state: IntArray
    registers: dict[str, FloatArray]
    status: IntArray
    error: IntArray
    tick: int = 0
    events: list[tuple[IntArray, IntArray, IntArray]] = field(default_factory=list)
    cache: FloatArray = field(default_factory=lambda: np.zeros((len(OUTPUTS), 0)))
    cached: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __post_init__(self) -> None:
        n = self.lane.shape[0]
        if self.cache.shape != (len(OUTPUTS), n):
            self.cache = np.full((len(OUTPUTS), n), np.nan)
            self.cached = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        """Number of lanes."""
        return int(self.lane.shape[0])

    def take(self, idx: IntArray) -> BatchState:
        """The lanes ``idx`` (a compaction); events are shared, not filtered."""
        return BatchState(self.lane[idx], self.state[idx],
                          {k: v[idx] for k, v in self.registers.items()},
                          self.status[idx], self.error[idx], self.tick, self.events,
                          self.cache[:, idx], self.cached[idx])

    def record(self) -> dict[int, list[tuple[int, int]]]:
        """Fired transitions per original lane: ``lane -> [(tick, code), ...]`` in order."""
        out: dict[int, list[tuple[int, int]]] = {}
        if not self.events:
            return out
        lanes = np.concatenate([e[0] for e in self.events])
        ticks = np.concatenate([e[1] for e in self.events])
        codes = np.concatenate([e[2] for e in self.events])
        order = np.lexsort((ticks, lanes))
        for i in order:
            out.setdefault(int(lanes[i]), []).append((int(ticks[i]), int(codes[i])))
        return out


@dataclass(frozen=True)
class StepOutput:
    """What one batch tick did, per lane.

    Attributes
    ----------
    speed, steer : ndarray
        Commanded outputs [mm/s], [rad] (NaN in lanes that failed).
    fired : ndarray of int
        Code of the transition fired (index into
        :attr:`BatchKernel.transition_ids`), :data:`NONE` for none.
    failed : ndarray of bool
        Lanes that ended in :data:`ERROR` on this tick.
    nonfinite : ndarray of bool
        Of those, lanes whose outputs evaluated without a partial operation
        but to a non-finite number (the reference closed loop reports the new
        state for these).
    """

    speed: FloatArray
    steer: FloatArray
    fired: IntArray
    failed: BoolArray
    nonfinite: BoolArray
