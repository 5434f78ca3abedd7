"""What :func:`sim.batch.run_batch` drives and what it returns.

The batch controller protocol (:class:`BatchController`, answering a
:class:`BatchCommand` per tick), the outcome codes and the per-lane
:class:`BatchResult` with its final-pose metrics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from baliza.sim.batch_geometry import footprint_corners
from baliza.sim.batch_world import BatchWorld
from baliza.sim.vehicle import VehicleParams, wrap_angle_np

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Outcome codes of :attr:`BatchResult.kind` (index into :data:`sim.loop.OUTCOME_KINDS`).
PARKED, COLLISION, REFUSED, TIMEOUT, CONTROLLER_ERROR = 0, 1, 2, 3, 4
KIND_NAMES: tuple[str, ...] = ("parked", "collision", "refused", "timeout", "controller_error")


# ------------------------------------------------------------------ controller protocol
class BatchCommand(Protocol):
    """What a batch controller answers per tick (arrays over its lanes)."""

    @property
    def speed(self) -> FloatArray:
        """Commanded speed [mm/s]."""
        ...

    @property
    def steer(self) -> FloatArray:
        """Commanded steering [rad]."""
        ...

    @property
    def fired(self) -> IntArray:
        """Code of the transition fired, ``-1`` for none."""
        ...

    @property
    def failed(self) -> BoolArray:
        """Lanes whose tick failed (they end as ``controller_error``)."""
        ...


class BatchController(Protocol):
    """What :func:`run_batch` needs of a batch controller.

    For instance :class:`fsm.batch.KernelController`. States and transitions
    are integer codes (names in ``state_names``); ``fired`` is ``-1`` where
    no transition fired.
    """

    @property
    def state_names(self) -> Sequence[str]:
        """State names, indexed by state code."""
        ...

    def reset(self, n: int) -> None:
        """Start ``n`` lanes in the initial state."""
        ...

    @property
    def states(self) -> IntArray:
        """Current state code of every lane."""
        ...

    @property
    def finished(self) -> BoolArray:
        """Lanes in a final state."""
        ...

    def step(self, readings: Mapping[str, Any], t: float) -> BatchCommand:
        """One tick of every lane."""
        ...

    def take(self, idx: IntArray) -> None:
        """Keep only the lanes ``idx`` (compaction)."""
        ...

    # Optional: ``reads``, the set of reading names the controller ever reads;
    # beams outside it are not cast (their readings are NaN, the noise draws
    # are the same).


# ------------------------------------------------------------------ result
@dataclass
class BatchResult:
    """Per-lane results of :func:`run_batch` (arrays indexed by lane).

    Attributes
    ----------
    kind : ndarray of int
        Outcome code; ``KIND_NAMES[kind]`` is the :data:`sim.loop.OUTCOME_KINDS` name.
    time_s : ndarray
        Simulated time at the end [s] (contact time for a collision).
    x, y, phi : ndarray
        Final pose [mm, mm, rad] (at the contact for a collision).
    state : ndarray of int
        Controller state code at the end (the state the reference reports).
    last_fired : ndarray of int
        Last transition code fired (``-1`` none).
    first_change_t : ndarray
        Time of the first state change [s] (NaN if none).
    ticks : ndarray of int
        Steps simulated.
    min_clearance : ndarray, shape (n, K)
        Smallest footprint-to-obstacle distance per obstacle [mm] (``inf``
        for padding obstacles).
    contact_obstacle : ndarray of int
        Index of the obstacle hit (``-1`` none); ``contact_point`` its point [mm].
    collision_state, collision_last : ndarray of int
        Controller state and last transition at the contact.
    heading_error, lateral_offset, gap_front, gap_rear, centring_error : ndarray
        Final-pose metrics as :func:`sim.metrics.final_metrics` [rad, mm].
    reference_checks : int
        How many lane-steps were decided by the reference collision check.
    """

    kind: IntArray
    time_s: FloatArray
    x: FloatArray
    y: FloatArray
    phi: FloatArray
    state: IntArray
    last_fired: IntArray
    first_change_t: FloatArray
    ticks: IntArray
    min_clearance: FloatArray
    contact_obstacle: IntArray
    contact_point: FloatArray
    collision_state: IntArray
    collision_last: IntArray
    heading_error: FloatArray = field(default_factory=lambda: np.zeros(0))
    lateral_offset: FloatArray = field(default_factory=lambda: np.zeros(0))
    gap_front: FloatArray = field(default_factory=lambda: np.zeros(0))
    gap_rear: FloatArray = field(default_factory=lambda: np.zeros(0))
    centring_error: FloatArray = field(default_factory=lambda: np.zeros(0))
    reference_checks: int = 0

    @property
    def n(self) -> int:
        """Number of lanes."""
        return int(self.kind.shape[0])

    def kinds(self) -> list[str]:
        """Outcome names per lane."""
        return [KIND_NAMES[int(k)] for k in self.kind]

    @property
    def maneuver_time_s(self) -> FloatArray:
        """Time from the first state change to the end [s] (NaN if none)."""
        return np.asarray(self.time_s - self.first_change_t, dtype=float)


def empty_result(n: int, k: int) -> BatchResult:
    """A result of ``n`` lanes and ``k`` obstacle columns with nothing filled in."""
    return BatchResult(
        kind=np.full(n, -1, dtype=np.int64), time_s=np.full(n, np.nan), x=np.full(n, np.nan),
        y=np.full(n, np.nan), phi=np.full(n, np.nan), state=np.full(n, -1, dtype=np.int64),
        last_fired=np.full(n, -1, dtype=np.int64), first_change_t=np.full(n, np.nan),
        ticks=np.zeros(n, dtype=np.int64), min_clearance=np.full((n, k), np.inf),
        contact_obstacle=np.full(n, -1, dtype=np.int64), contact_point=np.full((n, 2), np.nan),
        collision_state=np.full(n, -1, dtype=np.int64),
        collision_last=np.full(n, -1, dtype=np.int64),
    )


def final_metrics_lanes(res: BatchResult, world: BatchWorld, vehicle: VehicleParams) -> None:
    """Fill the final-pose metrics of ``res`` (vectorised :func:`sim.metrics.final_metrics`)."""
    res.heading_error = wrap_angle_np(res.phi)
    off = vehicle.centre_offset
    cy = res.y + np.sin(res.phi) * off + np.cos(res.phi) * 0.0
    res.lateral_offset = np.asarray(cy - world.row_y, dtype=float)
    corners = footprint_corners(res.x, res.y, res.phi, vehicle)
    xmin = corners[..., 0].min(axis=1)
    xmax = corners[..., 0].max(axis=1)
    res.gap_front = np.asarray(world.front_xmin - xmax, dtype=float)
    res.gap_rear = np.asarray(xmin - world.rear_xmax, dtype=float)
    res.centring_error = (res.gap_front - res.gap_rear) / 2
