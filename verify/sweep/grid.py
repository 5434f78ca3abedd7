"""Batch closed-loop runs of a table, and the (d, p) sweep of the paper's Fig. 9.

:func:`simulate_batch` is :func:`verify.closedloop.simulate` for many
scenarios at once: the table compiled by :class:`fsm.batch.KernelController`,
the worlds built by :func:`verify.closedloop.build_world` exactly as the
reference builds them, the lanes stepped by :func:`sim.batch.run_batch`. Its
noise-free lanes fire the same transitions at the same ticks and end with the
same outcome as the reference, with final poses equal to ~1e-9 mm; noisy
lanes draw the same random numbers as the reference run with the same seed
(see :mod:`sim.batch`). Scenarios with faults are run by the reference.

:func:`sweep` runs a (d, p) grid, optionally several seeds per cell, in
chunks of lanes on local worker processes or a Dask cluster, appending each
finished chunk to a CSV (so ``--resume`` loses nothing) and classifying every
run:

``parked-ok``      parked and every acceptance criterion of the table holds
``parked-short``   parked, but some acceptance criterion fails
``refused``        the controller never started (or gave up) and drove past the end of road
``collision``      the body touched an obstacle
``timeout``        time limit reached
``error``          the controller failed (controller_error)
"""

from __future__ import annotations

import csv
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO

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

FloatArray = NDArray[np.float64]

#: Outcome classes of a sweep cell, in legend order.
CLASSES: tuple[str, ...] = ("parked-ok", "parked-short", "refused", "collision", "timeout",
                            "error")

#: Metrics written to the sweep CSV (from the final pose), with units.
CSV_METRICS: tuple[tuple[str, str], ...] = (
    ("heading_error_deg", "deg"),
    ("lateral_offset_mm", "mm"),
    ("gap_front_mm", "mm"),
    ("gap_rear_mm", "mm"),
    ("centring_error_mm", "mm"),
    ("min_clearance_mm", "mm"),
    ("time_s", "s"),
)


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
                   track_clearance: bool = True) -> BatchRun:
    """Run ``table`` on every scenario with the batch kernel (see the module docstring).

    Scenarios are grouped by ``(noise, dt)``; each group is one
    :func:`sim.batch.run_batch` call. Scenarios with faults are run by
    :func:`verify.closedloop.simulate`. ``track_clearance=False`` skips the
    exact minimum-clearance bookkeeping (see :func:`sim.batch.run_batch`).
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
        kc = KernelController(table)
        sub = run_batch(kc, [w for i in idx if (w := worlds[i]) is not None], vehicle=veh, dt=dt,
                        t_max=[scs[i].t_max for i in idx], noise=noise,
                        seeds=[scs[i].seed for i in idx], track_clearance=track_clearance)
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


# ------------------------------------------------------------------ the sweep
@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Attributes
    ----------
    rules : str
        Rule file or bundled table name (each worker loads it).
    d_values, p_values : tuple of float
        Grid [mm].
    seeds : int
        Runs per cell (seeds ``0 .. seeds-1``); with more than one seed, rates.
    noise : bool
        Sensor noise on.
    world : tuple of (str, Any)
        Extra ``World.paper`` options (see :data:`verify.closedloop.WORLD_KEYS`).
    dt, t_max : float
        Simulator step and time limit [s].
    """

    rules: str
    d_values: tuple[float, ...]
    p_values: tuple[float, ...]
    seeds: int = 1
    noise: bool = False
    world: tuple[tuple[str, Any], ...] = ()
    dt: float = 0.02
    t_max: float = 120.0

    def cells(self) -> list[tuple[float, float]]:
        """All ``(d, p)`` cells, d-major."""
        return [(d, p) for d in self.d_values for p in self.p_values]


def default_ranges(table: Table) -> tuple[tuple[float, float, int], tuple[float, float, int]]:
    """Section 5's ranges: d from 0.15 W to 0.40 W in ~1 mm steps, p from p_min to 2 L (100).

    Returns
    -------
    (d_lo, d_hi, n_d), (p_lo, p_hi, n_p)
        [mm], counts.
    """
    c = table.constants
    w, length = c["W"], c["L"]
    d_lo, d_hi = 0.15 * w, 0.40 * w
    n_d = int(round(d_hi - d_lo)) + 1
    p_lo = c.get("p_min", math.sqrt(2 * c["l"] / math.tan(c["theta_max"]) * w
                                    + (length - c["b"]) ** 2))
    return (d_lo, d_hi, n_d), (float(p_lo), 2 * length, 100)


def linspace(lo: float, hi: float, n: int) -> tuple[float, ...]:
    """``n`` evenly spaced values from ``lo`` to ``hi`` (``lo`` alone for ``n == 1``)."""
    if n < 1:
        raise ValueError("a range needs at least one value")
    return tuple(float(v) for v in np.linspace(lo, hi, n))


_TABLES: dict[str, Table] = {}


def _table(rules: str) -> Table:
    t = _TABLES.get(rules)
    if t is None:
        from baliza.rules import load

        t = _TABLES[rules] = load(rules)
    return t


def run_chunk(spec: SweepSpec, cells: Sequence[tuple[float, float]]) -> list[dict[str, Any]]:
    """Run the cells of one chunk (all seeds) as one batch; one CSV row per cell.

    A top-level function of plain arguments, so process pools and Dask can
    ship it.
    """
    table = _table(spec.rules)
    world = dict(spec.world)
    scs = [Scenario(d, p, noise=spec.noise, seed=s, world=world, dt=spec.dt, t_max=spec.t_max)
           for d, p in cells for s in range(spec.seeds)]
    run = simulate_batch(table, scs)
    rows = []
    r = run.result
    for ci, (d, p) in enumerate(cells):
        lanes = range(ci * spec.seeds, (ci + 1) * spec.seeds)
        classes = [run.outcome_class(i) for i in lanes]
        counts = {c: classes.count(c) for c in CLASSES}
        best = max(CLASSES, key=lambda c: (counts[c], -CLASSES.index(c)))
        ia = np.asarray(list(lanes))
        clear = np.min(r.min_clearance[ia], axis=1)
        metrics = {
            "heading_error_deg": np.degrees(r.heading_error[ia]),
            "lateral_offset_mm": r.lateral_offset[ia],
            "gap_front_mm": r.gap_front[ia],
            "gap_rear_mm": r.gap_rear[ia],
            "centring_error_mm": r.centring_error[ia],
            "min_clearance_mm": clear,
            "time_s": r.time_s[ia],
        }
        row: dict[str, Any] = {"d": repr(float(d)), "p": repr(float(p)), "outcome": best,
                               "runs": spec.seeds}
        for c in CLASSES:
            row[f"rate_{c}"] = f"{counts[c] / spec.seeds:.6g}"
        for name, vals in metrics.items():
            vals = np.asarray(vals, dtype=float)
            ok = vals[np.isfinite(vals)]
            row[name] = f"{float(ok.mean()):.6g}" if ok.size else "nan"
        row["states"] = "->".join(run.states[ia[0]])
        rows.append(row)
    return rows


def csv_columns() -> list[str]:
    """Columns of the sweep CSV, in order."""
    return (["d", "p", "outcome", "runs"] + [f"rate_{c}" for c in CLASSES]
            + [m for m, _ in CSV_METRICS] + ["states"])


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """Rows of a sweep CSV (empty when the file does not exist)."""
    if not os.path.exists(path):
        return []
    with open(path, newline="") as fh:
        return [row for row in csv.DictReader(fh) if row.get("d") and row.get("p")]


def _key(d: float | str, p: float | str) -> tuple[float, float]:
    return (float(d), float(p))


class Progress:
    """A one-line progress bar on a stream (stderr); silent when disabled.

    Parameters
    ----------
    total : int
        Cells to do.
    enabled : bool
        Draw at all (callers pass ``stream.isatty() and not quiet``).
    """

    def __init__(self, total: int, enabled: bool, stream: TextIO | None = None) -> None:
        self.total = total
        self.done = 0
        self.enabled = enabled and total > 0
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()

    def advance(self, k: int) -> None:
        """``k`` more cells are done."""
        self.done += k
        if not self.enabled:
            return
        frac = self.done / self.total
        width = 30
        bar = "#" * int(round(frac * width))
        el = time.perf_counter() - self.t0
        self.stream.write(f"\r[{bar:<{width}}] {self.done}/{self.total} cells  {el:6.1f} s")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def chunked(cells: Sequence[tuple[float, float]], size: int) -> list[list[tuple[float, float]]]:
    """Consecutive chunks of at most ``size`` cells."""
    size = max(1, size)
    return [list(cells[i:i + size]) for i in range(0, len(cells), size)]


Executor = Callable[[SweepSpec, list[list[tuple[float, float]]]],
                    Iterator[list[dict[str, Any]]]]


def local_executor(workers: int) -> Executor:
    """Run chunks on ``workers`` local processes (in this process for ``workers <= 1``)."""

    def execute(spec: SweepSpec, chunks: list[list[tuple[float, float]]]
                ) -> Iterator[list[dict[str, Any]]]:
        if workers <= 1 or len(chunks) <= 1:
            for ch in chunks:
                yield run_chunk(spec, ch)
            return
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        with ProcessPoolExecutor(max_workers=workers) as pool:
            pending = {pool.submit(run_chunk, spec, ch) for ch in chunks}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()

    return execute


@dataclass
class SweepResult:
    """All rows of a sweep (resumed ones included) and what was run now.

    Attributes
    ----------
    rows : list of dict
        One row per cell (CSV values as strings), grid order.
    ran : int
        Cells simulated by this call (the others came from ``--resume``).
    seconds : float
        Wall time of this call [s].
    """

    spec: SweepSpec
    rows: list[dict[str, Any]]
    ran: int
    seconds: float

    def grid(self) -> NDArray[np.int64]:
        """Class index (into :data:`CLASSES`) per cell, shape ``(len(d), len(p))``; -1 missing."""
        by = {_key(r["d"], r["p"]): CLASSES.index(r["outcome"]) for r in self.rows}
        out = np.full((len(self.spec.d_values), len(self.spec.p_values)), -1, dtype=np.int64)
        for i, d in enumerate(self.spec.d_values):
            for j, p in enumerate(self.spec.p_values):
                out[i, j] = by.get(_key(d, p), -1)
        return out

    def counts(self) -> dict[str, int]:
        """Cells per outcome class."""
        return {c: sum(1 for r in self.rows if r["outcome"] == c) for c in CLASSES}

    def smallest_p(self, classes: Sequence[str] = ("parked-ok",)) -> FloatArray:
        """Per d, the smallest p whose cell is in ``classes`` (NaN: none) [mm]."""
        g = self.grid()
        ps = np.asarray(self.spec.p_values)
        codes = [CLASSES.index(c) for c in classes]
        out = np.full(len(self.spec.d_values), np.nan)
        for i in range(g.shape[0]):
            ok = np.flatnonzero(np.isin(g[i], codes))
            if ok.size:
                out[i] = ps[ok[0]]
        return out


def sweep(
    spec: SweepSpec,
    *,
    out: str | os.PathLike[str] | None = None,
    resume: bool = False,
    workers: int = 1,
    chunk: int | None = None,
    executor: Executor | None = None,
    progress: bool = False,
) -> SweepResult:
    """Run the (d, p) grid of ``spec`` (see the module docstring).

    Parameters
    ----------
    spec : SweepSpec
    out : path, optional
        CSV to write; every finished chunk is appended and flushed.
    resume : bool
        Keep the cells already in ``out`` and run only the others (without
        it, ``out`` is overwritten).
    workers : int
        Local worker processes (ignored when ``executor`` is given).
    chunk : int, optional
        Cells per chunk (one batch each); default splits the remaining cells
        into about two chunks per worker, at most 2000 cells.
    executor : callable, optional
        Runs chunks, yielding their rows as they finish (e.g.
        :func:`verify.distributed.dask_executor`).
    progress : bool
        Draw a progress bar on stderr.

    Returns
    -------
    SweepResult
    """
    t0 = time.perf_counter()
    done_rows: dict[tuple[float, float], dict[str, Any]] = {}
    if resume and out is not None:
        for row in read_csv(out):
            done_rows[_key(row["d"], row["p"])] = row
    cells = [c for c in spec.cells() if _key(*c) not in done_rows]
    par = max(1, workers)
    size = chunk if chunk else max(1, min(2000, math.ceil(len(cells) / (2 * par))))
    chunks = chunked(cells, size)
    run = executor if executor is not None else local_executor(workers)
    bar = Progress(len(cells), progress)
    fh: TextIO | None = None
    writer = None
    if out is not None:
        fresh = not (resume and os.path.exists(out) and os.path.getsize(out) > 0)
        fh = open(out, "w" if fresh else "a", newline="")  # noqa: SIM115 - closed below
        writer = csv.DictWriter(fh, fieldnames=csv_columns(), extrasaction="ignore")
        if fresh:
            writer.writeheader()
            fh.flush()
    try:
        if chunks:
            for rows in run(spec, chunks):
                for row in rows:
                    done_rows[_key(row["d"], row["p"])] = row
                if writer is not None and fh is not None:
                    writer.writerows(rows)
                    fh.flush()
                bar.advance(len(rows))
    finally:
        if fh is not None:
            fh.close()
    ordered = [done_rows[_key(*c)] for c in spec.cells() if _key(*c) in done_rows]
    return SweepResult(spec, ordered, len(cells), time.perf_counter() - t0)


# ------------------------------------------------------------------ the map
def plot_map(result: SweepResult, path: str | os.PathLike[str], table: Table,
             boundary: bool = True) -> dict[str, Any]:
    """Draw the (d, p) outcome map like the paper's Fig. 9, with the verifier's boundary.

    p runs along x, d along y; every cell is coloured by its outcome class.
    When :func:`verify.geometry.feasibility_boundary` is available, its
    p*(d) is drawn over the map (a note in the legend otherwise); p_min
    (Eq. 1) and p_min + 110 mm (section 5) are marked.

    Returns
    -------
    dict
        ``{"boundary": ndarray or None, "note": str}``: the verifier's p*(d)
        [mm] at the d values where it was computed (NaN elsewhere).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    spec = result.spec
    g = result.grid().astype(float)
    g[g < 0] = np.nan
    colours = ["#1a9850", "#a6d96a", "#bdbdbd", "#d73027", "#fdae61", "#7b3294"]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(-0.5, len(CLASSES) + 0.5), cmap.N)
    ps = np.asarray(spec.p_values)
    ds = np.asarray(spec.d_values)
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    ax.pcolormesh(_edges(ps), _edges(ds), g, cmap=cmap, norm=norm, shading="flat")
    handles: list[Any] = [Patch(color=colours[i], label=c) for i, c in enumerate(CLASSES)
                          if np.any(g == i)]
    p_min = float(table.constants.get("p_min", math.nan))
    drawn = None
    note = ""
    if boundary:
        try:
            from baliza.verify.geometry.proofs import feasibility_boundary

            # the verifier is exact but not cheap: at most 14 d values, joined by a line
            pick = np.unique(np.linspace(0, ds.size - 1, min(ds.size, 14)).round().astype(int))
            b = feasibility_boundary(table, ds[pick])
            drawn = np.full(ds.size, np.nan)
            drawn[pick] = np.asarray(b.p_star, dtype=float)
            (line,) = ax.plot(drawn[pick], ds[pick], color="black", lw=2.0, marker=".",
                              label="verifier p*(d)")
            handles.append(line)
        except Exception as exc:  # noqa: BLE001 - the map is still useful without it
            note = f"verifier boundary not drawn ({type(exc).__name__})"
            handles.append(Patch(color="white", label=note))
    if math.isfinite(p_min):
        handles.append(ax.axvline(p_min, color="tab:blue", ls=":", label="p_min (Eq. 1)"))
        handles.append(ax.axvline(p_min + 110.0, color="tab:blue", ls="--",
                                  label="p_min + 110 mm (paper)"))
    ax.set_xlabel("p, gap length [mm]")
    ax.set_ylabel("d, lateral distance [mm]")
    noise = "noise" if spec.noise else "noise-free"
    ax.set_title(f"{table.id}: outcome over (d, p), {spec.seeds} run(s) per cell, {noise}")
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    ax.set_xlim(_edges(ps)[0], _edges(ps)[-1])
    ax.set_ylim(_edges(ds)[0], _edges(ds)[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {"boundary": drawn, "note": note}


def _edges(v: FloatArray) -> FloatArray:
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

