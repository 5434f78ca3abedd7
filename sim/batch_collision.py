"""The collision stage of the batch lanes (see *Collision check* in :mod:`sim.batch`).

Tier 1 (box bounds, carried from step to step) and tier 2 (exact distances at
both ends of the step) screen every (lane, obstacle) pair; what they leave open
is decided by the reference :meth:`sim.collision.CollisionChecker.check_step`
on that lane alone. Lengths in [mm], headings in [rad], times in [s].
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numpy as np
from numpy.typing import NDArray

from baliza.sim.batch_geometry import pair_distances
from baliza.sim.batch_world import BatchWorld
from baliza.sim.collision import CollisionChecker, Contact
from baliza.sim.vehicle import Pose, VehicleParams
from baliza.sim.world import World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: The pairs computed exactly at the end of a step: lane indices, obstacle indices and
#: their distances [mm].
ExactPairs = tuple[IntArray, IntArray, FloatArray]

_TOL = 0.05  # the reference check_step tolerance [mm]
_BAND = 2 * _TOL  # margin [mm] within which the reference decides


def screen_step(lower: FloatArray, reach: FloatArray, alive: BoolArray | None,
                x: FloatArray, y: FloatArray, phi: FloatArray,
                x1: FloatArray, y1: FloatArray, phi1: FloatArray,
                vehicle: VehicleParams, world: BatchWorld) -> tuple[IntArray, ExactPairs | None]:
    """Tiers 1 and 2 of one step from the poses ``x, y, phi`` to ``x1, y1, phi1``.

    Parameters
    ----------
    lower : ndarray, shape (K, n)
        Lower bounds of the clearances [mm] at the start of the step.
    reach : ndarray, shape (n,)
        Upper bound of any body point's path length during the step [mm].
    alive : ndarray of bool, optional
        The lanes still moving (``None``: all of them).

    Returns
    -------
    decide : ndarray of int
        The lanes (ascending) that the reference check decides.
    exact : tuple of ndarray or None
        The pairs tier 2 computed at the end of the step (``None``: none).
    """
    cand = lower <= reach + (_BAND + 1e-6)
    if alive is not None:
        cand &= alive
    if not cand.any():
        return np.zeros(0, dtype=np.int64), None
    decide = np.zeros(x.shape[0], dtype=bool)  # lanes for the reference check
    oi, li = np.nonzero(cand)
    d1 = pair_distances(x1[li], y1[li], phi1[li], vehicle, world, li, oi)
    # max(d0, d1) - reach > band when already d1 - reach > band: d0 only for the rest
    near = np.flatnonzero(d1 - reach[li] <= _BAND)
    if near.size:
        ln, on = li[near], oi[near]
        d0 = pair_distances(x[ln], y[ln], phi[ln], vehicle, world, ln, on)
        d1n = d1[near]
        close = (d1n <= 0.0) | (np.maximum(d0, d1n) - reach[ln] <= _BAND)
        decide[ln[close]] = True
    return np.flatnonzero(decide), (li, oi, d1)


def start_contact(world: World, vehicle: VehicleParams, x: float, y: float, phi: float,
                  clear: FloatArray) -> tuple[int, tuple[float, float]]:
    """Obstacle index and a contact point [mm] of a lane that starts in contact.

    ``clear`` is the lane's row of batch clearances [mm] (its smallest entry
    names the obstacle when the reference's own clearances see no contact).
    """
    chk = CollisionChecker(world, vehicle)
    pose = Pose(x, y, phi)
    c = chk.clearance(pose)
    hit = int(np.flatnonzero(c <= 0.0)[0]) if (c <= 0.0).any() else int(np.argmin(clear))
    region = vehicle.footprint(pose).intersection(chk.polygons[hit])
    pt = region.representative_point()
    return hit, (float(pt.x), float(pt.y))


def _reference_check(
    checkers: dict[int, CollisionChecker], i: int, world: BatchWorld, veh: VehicleParams,
    step_fn: Callable[..., Pose], x: float, y: float, phi: float, v: float, th: float,
    dt: float, t0: float,
) -> Contact | None:
    """The reference's exact check of one lane's step (see the module docstring)."""
    chk = checkers.get(i)
    if chk is None:
        chk = checkers[i] = CollisionChecker(world.worlds[i], veh)
    start = Pose(x, y, phi)

    def pose_at(tau: float) -> Pose:
        return cast(Pose, step_fn(start, v, th, tau, veh))

    return chk.check_step(pose_at, dt, t0, chk.clearance(start))
