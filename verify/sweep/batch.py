"""Batch closed-loop runs of a table: many scenarios stepped at once.

:func:`simulate_batch` is :func:`baliza.verify.closedloop.world.simulate` for many
scenarios at once: the table compiled by :class:`baliza.fsm.batch.KernelController`,
the worlds built by :func:`baliza.verify.closedloop.world.build_world` exactly as the
reference builds them, the lanes stepped by :func:`baliza.sim.batch.run_batch`. Its
noise-free lanes fire the same transitions at the same ticks and end with the
same outcome as the reference, with final poses equal to ~1e-9 mm; noisy
lanes draw the same random numbers as the reference run with the same seed
(see :mod:`baliza.sim.batch`). Scenarios with faults are run by the reference.

Every run is classified (:data:`CLASSES`):

``parked-ok``      parked and every acceptance criterion of the table holds
``parked-short``   parked, but some acceptance criterion fails
``refused``        the controller never started (or gave up) and drove past the end of road
``collision``      the body touched an obstacle
``timeout``        time limit reached
``error``          the controller failed (controller_error)
"""


from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.fsm.batch import KernelController, visited_states
from baliza.rules.evaluate import compile_numpy
from baliza.rules.model import METRICS, Table
from baliza.sim import AcceptanceResult, Collision, FinalMetrics, Outcome, Pose
from baliza.sim.batch import (
    COLLISION,
    CONTROLLER_ERROR,
    KIND_NAMES,
    PARKED,
    BatchResult,
    empty_result,
    run_batch,
)
from baliza.verify.closedloop.world import Scenario, build_world, simulate, vehicle_of

#: Outcome classes of a sweep cell, in legend order.
CLASSES: tuple[str, ...] = ("parked-ok", "parked-short", "refused", "collision", "timeout",
                            "error")



# ------------------------------------------------------------------ acceptance
def acceptance_lanes(table: Table, res: BatchResult) -> tuple[NDArray[np.bool_],
                                                              dict[str, NDArray[np.bool_]]]:
    """The table's acceptance criteria over all lanes (vectorised ``table_acceptance``).

    A criterion reading a NaN metric fails, as in
    :func:`verify.closedloop.table_acceptance`.

    Returns
    -------
    passed : ndarray of bool
        ``parked`` and every criterion holds.
    criteria : dict of str to ndarray of bool
    """
    env: dict[str, Any] = dict(table.constants)
    for name in METRICS:
        env[name] = np.asarray(getattr(res, name), dtype=float)
    n = res.n
    crit: dict[str, NDArray[np.bool_]] = {}
    with np.errstate(all="ignore"):
        for c in table.acceptance:
            reads = c.expr.names() & set(METRICS)
            nan = np.zeros(n, dtype=bool)
            for r in reads:
                nan |= np.isnan(env[r])
            val = np.broadcast_to(np.asarray(compile_numpy(c.expr)(env), dtype=bool), (n,))
            crit[c.id] = val & ~nan
    passed = res.kind == PARKED
    for v in crit.values():
        passed = passed & v
    return np.asarray(passed, dtype=bool), crit


# ------------------------------------------------------------------ batch runs
@dataclass
class BatchRun:
    """Results of :func:`simulate_batch`, one lane per scenario (in order).

    Attributes
    ----------
    table : Table
    scenarios : tuple of Scenario
    result : BatchResult
        Per-lane arrays (kinds, final poses, metrics, clearances).
    fired : list of list of (int, str)
        Per lane, ``(tick, transition id)`` of every fired transition.
    states : list of tuple of str
        Per lane, the states visited (repeats collapsed), as ``Outcome.states``.
    passed : ndarray of bool
        Acceptance verdict per lane; ``criteria`` per criterion.
    obstacle_names : list of tuple of str
        Per lane, the obstacle names (index of ``min_clearance`` columns).
    reference : dict of int to Outcome
        Lanes run by the reference (scenarios with faults).
    """

    table: Table
    scenarios: tuple[Scenario, ...]
    result: BatchResult
    fired: list[list[tuple[int, str]]]
    states: list[tuple[str, ...]]
    passed: NDArray[np.bool_]
    criteria: dict[str, NDArray[np.bool_]]
    obstacle_names: list[tuple[str, ...]]
    reference: dict[int, Outcome] = field(default_factory=dict)

    def kind(self, i: int) -> str:
        """Outcome kind of lane ``i`` (:data:`sim.loop.OUTCOME_KINDS`)."""
        if i in self.reference:
            return self.reference[i].kind
        return KIND_NAMES[int(self.result.kind[i])]

    def outcome_class(self, i: int) -> str:
        """Sweep class of lane ``i`` (one of :data:`CLASSES`)."""
        kind = self.kind(i)
        if kind == "parked":
            ok = self.reference[i].acceptance.passed if i in self.reference \
                else bool(self.passed[i])
            return "parked-ok" if ok else "parked-short"
        return {"controller_error": "error"}.get(kind, kind)

    def outcome(self, i: int) -> Outcome:
        """Lane ``i`` as a :class:`sim.Outcome` (no trace), comparable with the reference."""
        if i in self.reference:
            return self.reference[i]
        r = self.result
        names = self.obstacle_names[i]
        pose = Pose(float(r.x[i]), float(r.y[i]), float(r.phi[i]))
        clear = {nm: float(r.min_clearance[i, j]) for j, nm in enumerate(names)}
        kind = KIND_NAMES[int(r.kind[i])]
        metrics = FinalMetrics(
            outcome=kind, pose=pose, heading_error=float(r.heading_error[i]),
            lateral_offset=float(r.lateral_offset[i]), gap_front=float(r.gap_front[i]),
            gap_rear=float(r.gap_rear[i]), centring_error=float(r.centring_error[i]),
            time_s=float(r.time_s[i]), maneuver_time_s=float(r.maneuver_time_s[i]),
            min_clearance=clear)
        tr_ids = tuple(t.id for t in self.table.transitions)
        st_names = tuple(s.name for s in self.table.states)
        last = None if r.last_fired[i] < 0 else tr_ids[int(r.last_fired[i])]
        collision = None
        if r.kind[i] == COLLISION:
            cl = None if r.collision_last[i] < 0 else tr_ids[int(r.collision_last[i])]
            collision = Collision(names[int(r.contact_obstacle[i])],
                                  (float(r.contact_point[i, 0]), float(r.contact_point[i, 1])),
                                  float(r.time_s[i]), pose, st_names[int(r.collision_state[i])],
                                  cl)
        error = None
        if r.kind[i] == CONTROLLER_ERROR:
            error = "ControllerError: batch kernel"
        return Outcome(
            kind=kind, time_s=float(r.time_s[i]), final_pose=pose, metrics=metrics,
            acceptance=AcceptanceResult(bool(self.passed[i]),
                                        {k: bool(v[i]) for k, v in self.criteria.items()}),
            states=self.states[i], state=st_names[int(r.state[i])], last_transition=last,
            collision=collision, error=error, seed=self.scenarios[i].seed, trace=None)


def simulate_batch(table: Table, scenarios: Sequence[Scenario], *,
                   track_clearance: bool = True,
                   controller: Callable[[Table], KernelController] | None = None
                   ) -> BatchRun:
    """Run ``table`` on every scenario with the batch kernel (see the module docstring).

    Scenarios are grouped by ``(noise, dt)``; each group is one
    :func:`sim.batch.run_batch` call, every lane with its scenario's
    ``scan_phase``. Scenarios with faults are run by
    :func:`verify.closedloop.simulate`. ``track_clearance=False`` skips the
    exact minimum-clearance bookkeeping (see :func:`sim.batch.run_batch`).
    ``controller`` builds the batch controller of each group (default
    :class:`fsm.batch.KernelController`; a subclass may observe the ticks).
    """
    scs = tuple(scenarios)
    n = len(scs)
    veh = vehicle_of(table)
    kernel_ids = tuple(t.id for t in table.transitions)
    reference: dict[int, Outcome] = {}
    groups: dict[tuple[bool, float], list[int]] = {}
    for i, sc in enumerate(scs):
        if sc.faults:
            reference[i] = simulate(table, sc, record=False)
        else:
            groups.setdefault((bool(sc.noise), float(sc.dt)), []).append(i)
    worlds = [None if i in reference else build_world(table, sc) for i, sc in enumerate(scs)]
    k_obs = max([len(w.obstacles) for w in worlds if w is not None] + [1])
    res = empty_result(n, k_obs)
    for arr in ("heading_error", "lateral_offset", "gap_front", "gap_rear", "centring_error"):
        setattr(res, arr, np.full(n, np.nan))
    fired: list[list[tuple[int, str]]] = [[] for _ in range(n)]
    states: list[tuple[str, ...]] = [() for _ in range(n)]
    for (noise, dt), idx in groups.items():
        kc = (controller or KernelController)(table)
        sub = run_batch(kc, [w for i in idx if (w := worlds[i]) is not None], vehicle=veh, dt=dt,
                        t_max=[scs[i].t_max for i in idx], noise=noise,
                        seeds=[scs[i].seed for i in idx], track_clearance=track_clearance,
                        scan_phase=[scs[i].scan_phase for i in idx])
        rec = kc.record()
        ia = np.asarray(idx)
        for name in ("kind", "time_s", "x", "y", "phi", "state", "last_fired", "first_change_t",
                     "ticks", "contact_obstacle", "collision_state", "collision_last",
                     "heading_error", "lateral_offset", "gap_front", "gap_rear",
                     "centring_error"):
            getattr(res, name)[ia] = getattr(sub, name)
        res.contact_point[ia] = sub.contact_point
        res.min_clearance[ia, : sub.min_clearance.shape[1]] = sub.min_clearance
        res.reference_checks += sub.reference_checks
        for j, i in enumerate(idx):
            lane_rec = rec.get(j, [])
            fired[i] = [(tick, kernel_ids[c]) for tick, c in lane_rec]
            states[i] = visited_states(kc.kernel, lane_rec)
    passed, criteria = acceptance_lanes(table, res)
    names = [w.names if w is not None else () for w in worlds]
    return BatchRun(table, scs, res, fired, states, passed, criteria, names, reference)

