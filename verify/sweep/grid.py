"""The (d, p) sweep of the paper's Fig. 9.

:func:`sweep` runs a (d, p) grid, optionally several seeds per cell, in chunks of
lanes (:func:`baliza.verify.sweep.batch.simulate_batch`) on local worker processes
or a Dask cluster (:mod:`baliza.verify.sweep.executors`), appending each finished
chunk to a CSV (so ``--resume`` loses nothing) and classifying every run into one
of :data:`baliza.verify.sweep.batch.CLASSES`.

Scan phase
----------
``SweepSpec.scan_phase`` is the time of the first laser scan [s] of every run
(:attr:`baliza.sim.sensors.LidarModel.scan_phase`, in ``[0, 0.1)``), or
``"random"``: each run (cell ``(d, p)``, seed ``s``) then gets its own phase,
:func:`random_phase`::

    0.1 * numpy.random.default_rng([s, bits(d), bits(p)]).random()

where ``bits(x)`` is the IEEE-754 binary64 pattern of ``x`` [mm] read as an
unsigned 64-bit integer. The phase is a function of the run alone (not of the
grid, the chunking or the worker), so the same sweep draws the same phases, and
every row records them (column ``scan_phase``) with the ``baliza sim`` command
of its seed-0 run (column ``replay``).
"""


from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import struct
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextvars import ContextVar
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
    scan_phase : float or "random"
        Time of the first laser scan of every run [s], in ``[0, 0.1)``; or
        ``"random"``: a phase per run, :func:`random_phase` (see *Scan phase*
        in the module docstring).
    """

    rules: str
    d_values: tuple[float, ...]
    p_values: tuple[float, ...]
    seeds: int = 1
    noise: bool = False
    world: tuple[tuple[str, Any], ...] = ()
    dt: float = 0.02
    t_max: float = 120.0
    scan_phase: float | str = 0.0

    def __post_init__(self) -> None:
        if self.scan_phase != RANDOM:
            if isinstance(self.scan_phase, str) or not _phase_ok(float(self.scan_phase)):
                raise ValueError(f"scan_phase must be in [0, {SCAN_PERIOD}) s or "
                                 f"{RANDOM!r}, got {self.scan_phase!r}")

    def cells(self) -> list[tuple[float, float]]:
        """All ``(d, p)`` cells, d-major."""
        return [(d, p) for d in self.d_values for p in self.p_values]

    def phase(self, d: float, p: float, seed: int) -> float:
        """The scan phase [s] of the run of cell ``(d, p)`` with ``seed``."""
        if self.scan_phase == RANDOM:
            return random_phase(d, p, seed)
        return float(self.scan_phase)


#: ``SweepSpec.scan_phase`` for a phase drawn per run (:func:`random_phase`)
RANDOM = "random"
#: Scanner period [s] (10 Hz, :class:`baliza.sim.sensors.LidarModel`): phases lie in [0, it)
SCAN_PERIOD = 0.1


def _phase_ok(phase: float) -> bool:
    return math.isfinite(phase) and 0.0 <= phase < SCAN_PERIOD


def random_phase(d: float, p: float, seed: int) -> float:
    """The scan phase [s] of the run of cell ``(d, p)`` [mm] with ``seed`` under
    ``scan_phase="random"``: ``0.1 * default_rng([seed, bits(d), bits(p)]).random()``,
    ``bits`` the binary64 pattern of the float as an unsigned integer; in ``[0, 0.1)``.

    >>> random_phase(65.0, 900.0, 0) == random_phase(65.0, 900.0, 0)
    True
    >>> 0.0 <= random_phase(65.0, 900.0, 1) < 0.1
    True
    """
    (bd,) = struct.unpack("<Q", struct.pack("<d", float(d)))
    (bp,) = struct.unpack("<Q", struct.pack("<d", float(p)))
    phase = SCAN_PERIOD * float(np.random.default_rng([int(seed), bd, bp]).random())
    return min(phase, math.nextafter(SCAN_PERIOD, 0.0))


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


#: loaded tables by ``name#sha256=<hash of the text>``: an edited file is loaded anew
_TABLES: dict[str, Table] = {}
#: tables a Dask task runs, by the name the spec gives (:func:`executors.on_worker`)
_GIVEN: ContextVar[dict[str, Table] | None] = ContextVar("baliza_given_tables", default=None)


def table_key(text: str, name: str) -> str:
    """The cache key of a table's text read from file ``name``."""
    return f"{name}#sha256={hashlib.sha256(text.encode('utf-8')).hexdigest()}"


def cached_table(text: str, name: str) -> Table:
    """The table of ``text`` (read from ``name``), loaded once per distinct text."""
    key = table_key(text, name)
    t = _TABLES.get(key)
    if t is None:
        from baliza.rules import load_text

        t = _TABLES[key] = load_text(text, name)
    return t


def _table(rules: str) -> Table:
    """The table ``rules`` names, as its file reads now (or as the client sent it, in
    a Dask task)."""
    given = _GIVEN.get()
    if given is not None and rules in given:
        return given[rules]
    from baliza.rules.errors import RuleError, RuleErrors
    from baliza.rules.loader import read_source

    try:
        text, name = read_source(rules)
    except RuleError as exc:
        raise RuleErrors([exc]) from None
    return cached_table(text, name)


def run_chunk(spec: SweepSpec, cells: Sequence[tuple[float, float]]) -> list[dict[str, Any]]:
    """Run the cells of one chunk (all seeds) as one batch; one CSV row per cell.

    Column ``scan_phase`` holds the scan phase [s] of the cell's runs: one value
    when all have it, else one per seed ``0 .. seeds-1`` joined by ``;``; column
    ``replay`` the ``baliza sim`` command of its seed-0 run (with ``--scan-phase``
    when the phase is not 0).

    A top-level function of plain arguments, so process pools and Dask can
    ship it.
    """
    table = _table(spec.rules)
    world = dict(spec.world)
    scs = [Scenario(d, p, noise=spec.noise, seed=s, world=world, dt=spec.dt, t_max=spec.t_max,
                    scan_phase=spec.phase(d, p, s))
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
        phases = [scs[i].scan_phase for i in lanes]
        row["scan_phase"] = (repr(phases[0]) if len(set(phases)) == 1
                             else ";".join(repr(v) for v in phases))
        row["replay"] = scs[ci * spec.seeds].replay_command(spec.rules)
        rows.append(row)
    return rows


def csv_columns() -> list[str]:
    """Columns of the sweep CSV, in order."""
    return (["d", "p", "outcome", "runs"] + [f"rate_{c}" for c in CLASSES]
            + [m for m, _ in CSV_METRICS] + ["states", "scan_phase", "replay", "sweep"])


class ResumeMismatch(ValueError):
    """``--resume`` on a CSV written by another sweep (table, grid or settings)."""


def spec_stamp(spec: SweepSpec) -> dict[str, Any]:
    """What ties a CSV row to its sweep: the table's SHA-256 and every setting.

    The grid is recorded by its size and a SHA-256 of its exact values. Every row
    carries :func:`sweep_id`, the SHA-256 of this stamp, so rows of another grid,
    another table (even an edited file of the same name) or other settings are
    refused on ``--resume`` instead of passed off as this sweep's.
    """
    table = _table(spec.rules)
    try:
        with open(table.file, "rb") as fh:
            table_sha = hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        table_sha = ""
    grid = json.dumps([list(map(repr, spec.d_values)), list(map(repr, spec.p_values))])
    return {"format": 1, "table": table.id, "table_sha256": table_sha,
            "grid": [len(spec.d_values), len(spec.p_values)],
            "grid_sha256": hashlib.sha256(grid.encode()).hexdigest(),
            "seeds": spec.seeds, "noise": spec.noise, "world": [list(w) for w in spec.world],
            "dt": spec.dt, "t_max": spec.t_max, "scan_phase": spec.scan_phase}


def sweep_id(spec: SweepSpec) -> str:
    """The ``sweep`` column of every row: 16 hex digits of the SHA-256 of the stamp."""
    text = json.dumps(spec_stamp(spec), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class ResumedRows:
    """What :func:`read_resume` kept of a CSV, and what it dropped [rows]."""

    rows: list[dict[str, str]]
    dropped: int
    torn: bool


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """Rows of a sweep CSV (empty when the file does not exist); a torn last line, rows
    that do not parse and duplicates are skipped."""
    return read_resume(path, None).rows


def _split_lines(data: bytes) -> tuple[list[str], bool]:
    """Complete lines of ``data`` (each ended by a newline) and whether a torn
    (unterminated) last line was left out."""
    text = data.decode("utf-8", errors="replace")
    torn = bool(text) and not text.endswith("\n")
    lines = text.split("\n")
    return lines[:-1], torn and bool(lines[-1])


def _valid_row(row: dict[str, str | None]) -> bool:
    """Every column present, its numbers parse and its outcome is a class."""
    if None in row or any(row.get(c) is None for c in csv_columns()):
        return False  # too many or too few fields
    if row["outcome"] not in CLASSES:
        return False
    try:
        _key(row["d"] or "", row["p"] or "")
        float(row["runs"] or "")
        for c in CLASSES:
            float(row[f"rate_{c}"] or "")
        if not all(_phase_ok(float(v)) for v in (row["scan_phase"] or "").split(";")):
            return False
    except ValueError:
        return False
    return True


def read_resume(path: str | os.PathLike[str], spec: SweepSpec | None,
                sid: str | None = None) -> ResumedRows:
    """The complete, valid rows of a sweep CSV, for ``spec`` (``None``: any sweep).

    A row is kept only if its line is complete (ends in a newline), it has every
    column, its numbers parse, its outcome is a class, and its cell belongs to the
    grid of ``spec``; the first row of a cell wins. With ``spec``, a complete row
    of another sweep (its ``sweep`` column is not :func:`sweep_id`) makes the
    whole file :class:`ResumeMismatch`: it is not this sweep's CSV. ``sid`` is
    :func:`sweep_id` of ``spec`` when the caller has it already.
    """
    if not os.path.exists(path):
        return ResumedRows([], 0, False)
    with open(path, "rb") as fh:
        lines, torn = _split_lines(fh.read())
    if not lines:
        return ResumedRows([], int(torn), torn)
    reader = csv.DictReader(io.StringIO("\n".join(lines) + "\n"))
    if list(reader.fieldnames or ()) != csv_columns():
        raise ResumeMismatch(f"{path}: not a sweep CSV of this baliza version (its header "
                             "differs); write a new --out")
    cells = {_key(*c) for c in spec.cells()} if spec is not None else None
    if sid is None and spec is not None:
        sid = sweep_id(spec)
    kept: dict[tuple[float, float], dict[str, str]] = {}
    dropped = int(torn)
    for row in reader:
        if not _valid_row(row):
            dropped += 1
            continue
        if sid is not None and row["sweep"] != sid:
            raise ResumeMismatch(
                f"{path} holds rows of another sweep (sweep id {row['sweep']}, this sweep "
                f"{sid}: the table's SHA-256, the grid, seeds, noise, world, dt, t_max "
                "or scan phase differ); resume with the same table and options, or write a "
                "new --out")
        key = _key(row["d"], row["p"])
        if (cells is not None and key not in cells) or key in kept:
            dropped += 1
            continue
        kept[key] = row
    return ResumedRows(list(kept.values()), dropped, torn)


def _csv_text(rows: Sequence[dict[str, Any]], header: bool = False) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=csv_columns(), extrasaction="ignore",
                            lineterminator="\n")
    if header:
        writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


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
    resumed, dropped : int
        Rows kept from the CSV by ``--resume``, and rows dropped there (a torn
        last line, rows that do not parse or are not cells of this grid,
        duplicates): those cells are run again.
    """

    spec: SweepSpec
    rows: list[dict[str, Any]]
    ran: int
    seconds: float
    resumed: int = 0
    dropped: int = 0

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
    kept = ResumedRows([], 0, False)
    sid = sweep_id(spec)  # reads and hashes the table file: once per sweep
    if resume and out is not None and os.path.exists(out) and os.path.getsize(out) > 0:
        kept = read_resume(out, spec, sid)
        for row in kept.rows:
            done_rows[_key(row["d"], row["p"])] = row
    cells = [c for c in spec.cells() if _key(*c) not in done_rows]
    par = max(1, workers)
    size = chunk if chunk else max(1, min(2000, math.ceil(len(cells) / (2 * par))))
    chunks = chunked(cells, size)
    run = executor if executor is not None else local_executor(workers)
    bar = Progress(len(cells), progress)
    fh: TextIO | None = None
    if out is not None:
        fh = _open_out(out, kept.rows)
    try:
        if chunks:
            for rows in run(spec, chunks):
                for row in rows:
                    row["sweep"] = sid
                    done_rows[_key(row["d"], row["p"])] = row
                if fh is not None:
                    fh.write(_csv_text(rows))  # whole rows, each ending in a newline
                    fh.flush()
                bar.advance(len(rows))
    finally:
        if fh is not None:
            fh.close()
    ordered = [done_rows[_key(*c)] for c in spec.cells() if _key(*c) in done_rows]
    return SweepResult(spec, ordered, len(cells), time.perf_counter() - t0,
                       resumed=len(kept.rows), dropped=kept.dropped)


def _open_out(out: str | os.PathLike[str], kept: Sequence[dict[str, Any]]) -> TextIO:
    """The CSV, rewritten with its header and the ``kept`` rows (atomically: a torn
    or invalid line never stays in front of new rows), open for appending."""
    text = _csv_text(kept, header=True)
    tmp = f"{os.fspath(out)}.tmp"
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, out)
    return open(out, "a", encoding="utf-8", newline="")  # noqa: SIM115 - closed by sweep


