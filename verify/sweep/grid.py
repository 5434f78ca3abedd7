"""The (d, p) sweep of the paper's Fig. 9.

:func:`sweep` runs a (d, p) grid, optionally several seeds per cell, in chunks of
lanes (:func:`baliza.verify.sweep.batch.simulate_batch`) on local worker processes
or a Dask cluster (:mod:`baliza.verify.sweep.executors`), appending each finished
chunk to a CSV (so ``--resume`` loses nothing) and classifying every run into one
of :data:`baliza.verify.sweep.batch.CLASSES`.
"""


from __future__ import annotations

import csv
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from baliza.rules.model import Table
from baliza.verify.closedloop.world import Scenario
from baliza.verify.sweep.batch import CLASSES, simulate_batch

FloatArray = NDArray[np.float64]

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


