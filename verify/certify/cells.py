"""The certificate over (d, p): cells, verdicts, refinement, counterexamples.

The domain is cut into square cells; :func:`verify.certify.reach.reach` tells
what may happen in each (every d and p of the cell, every start in the start
range, every scan phase). A cell is

* ``parks``: every run parks, no contact, no controller error, and every
  acceptance criterion holds for every final pose;
* ``parks-short``: every run parks without contact or error, some criterion may
  fail (its worst case is reported);
* ``refuses``: every run drives on to the end of the road without contact;
* ``safe``: no run touches anything or errs, the outcomes are mixed;
* ``violated``: a concrete run of the reference simulator inside the cell touched
  an obstacle or failed, with the ``baliza sim`` command that replays it;
* ``unknown``: a contact or error could not be excluded, none was found, and the
  cell is at ``min_cell`` or the budget ran out.

Undecided and mixed cells are split in four (down to ``min_cell``) and analysed
again.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from baliza.rules.interval import Interval
from baliza.rules.model import Table
from baliza.verify.certify.reach import CellFacts, ReachConfig, reach
from baliza.verify.progress import note

VERDICTS: tuple[str, ...] = ("parks", "parks-short", "refuses", "safe", "violated", "unknown")

Box = tuple[float, float, float, float]  # d0, d1, p0, p1 [mm]
T = TypeVar("T")


#: lanes kept per cell, scan phase and state (and per set of registers) under bounded
#: errors (:meth:`CertifySpec.reach_config`)
NOISY_PER_GROUP, NOISY_PER_POSE = 400, 100
#: most cells per reach batch: the reach's cost per cell falls with the cells it runs at
#: once (its numpy calls are shared), from 0.32 s at 100 cells to 0.16 s at 400 and
#: 0.13 s at 1200 on ``paper`` (CPU, measured beside a benchmark); under bounded errors
#: a cell may hold up to 8 times more lanes (the caps above), and its batches stay at
#: the 400 cells they had before, so that a batch holds at most 400 000 lanes
#: (:attr:`ReachConfig.max_lanes`) as before
CHUNK, CHUNK_NOISY = 1500, 400
#: the fine pass (:attr:`CertifySpec.fine_pass`): the lane caps and the lanes' bound
#: (:class:`~verify.certify.reach.ReachConfig` ``per_group``, ``per_pose``,
#: ``max_lanes``) this many times those of the first passes, and its batches as many
#: times smaller; the slices of a lane at a scan (``slices``) ``FINE_SLICES`` times
FINE_CAPS, FINE_SLICES = 8, 4
#: the guided rounds of the screen (:attr:`CertifySpec.witness_rounds`): moves around
#: each of the runs that came closest, how many of those, and the first round's step
#: (a share of each range of the cell; each round takes ``GUIDE_SHRINK`` of the last)
GUIDE_MOVES, GUIDE_BEST, GUIDE_STEP, GUIDE_SHRINK = 16, 4, 0.3, 0.4


def phase_seconds(m: int, dt: float) -> float:
    """A ``--scan-phase`` [s] whose first scan falls on step ``m`` (mid-step, clear of the
    simulator's 1e-9 s tolerance): 0 for m = 0, else ``(m - 1/2) dt``."""
    return 0.0 if m == 0 else round((m - 0.5) * dt, 12)


@dataclass(frozen=True)
class CertifySpec:
    """What to certify.

    Attributes
    ----------
    rules : str
        Rule file or bundled table name.
    d, p : (float, float)
        The domain [mm].
    cell, min_cell : float
        Side of the first cells and of the smallest after splitting [mm].
    start : (float, float)
        Range of the start position: how far the moving car's front bumper starts
        ahead of the rear car's rear bumper [mm] (``start_offset`` of the paper
        layout; the default of ``baliza sim`` is 240).
    phases : tuple of int
        Scan-phase indices m: the first scan at step m (:func:`phase_seconds`); 0..5
        are every timing of the 10 Hz scans against the 50 Hz steps.
    budget : int
        Most cells analysed in all (splits included).
    witness_runs : int
        Reference-simulator runs tried in each cell whose contact stays possible.
    witness_screen : int
        Noise-free batch-kernel runs screened in each such cell first; those that
        collide or err are replayed in the reference simulator (at most
        ``witness_runs`` of them) before the ``witness_runs`` runs (:func:`screen`).
    witness_rounds : int
        Rounds of the screen guided by the clearance, after its ``witness_screen``
        runs, in a cell where none collided or erred: :data:`GUIDE_MOVES` runs near
        each of the :data:`GUIDE_BEST` runs that came closest to an obstacle so far,
        in a neighbourhood that shrinks each round (:func:`screen`).
    dt, t_max : float
        Simulator step and time limit [s].
    chunk : int or None
        Most cells per reach batch (a worker's job); ``None``: :data:`CHUNK`, or
        :data:`CHUNK_NOISY` under bounded errors (:attr:`batch_cells`).
    lateral : (float, float)
        Range of the start's lateral offset [mm] (towards the road; 0: the centreline).
    heading : (float, float)
        Range of the start heading [rad] (0: parallel to the row).
    laser_abs, laser_rel, compass, odometer_rel : float
        Error bounds (:class:`~verify.certify.reach.ReachConfig`): laser [mm] and
        relative, compass [rad], odometer scale (relative); 0 is noise-free.
    fine_pass : bool
        Analyse once more, with finer joins and slices (:meth:`reach_config` with
        ``fine``), each cell of ``min_cell`` where a contact, an error or an
        invariant failure stays possible, before the counterexample search, and each
        ``parks-short`` cell of ``min_cell`` whose criterion may fail and may pass.
    """

    rules: str
    d: tuple[float, float]
    p: tuple[float, float]
    cell: float = 2.5
    min_cell: float = 1.25
    start: tuple[float, float] = (239.0, 241.0)
    phases: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    budget: int = 5000
    witness_runs: int = 6
    witness_screen: int = 128
    witness_rounds: int = 3
    dt: float = 0.02
    t_max: float = 120.0
    chunk: int | None = None
    lateral: tuple[float, float] = (0.0, 0.0)
    heading: tuple[float, float] = (0.0, 0.0)
    laser_abs: float = 0.0
    laser_rel: float = 0.0
    compass: float = 0.0
    odometer_rel: float = 0.0
    fine_pass: bool = True

    def reach_config(self, fine: bool = False) -> ReachConfig:
        """The closed loop of the spec (``fine``: of the fine pass).

        Under bounded errors a reading takes many values (about 20 under a laser error
        of 10 mm), each latching its own registers and so its own arcs: the lanes of a
        cell, phase and state are then capped at :data:`NOISY_PER_GROUP` (and
        :data:`NOISY_PER_POSE` per set of registers) instead of the noise-free caps of
        :class:`ReachConfig`, so that lanes of different planned radii stay apart (their
        hull would widen the arcs by the radii's spread).

        The fine pass joins less and slices more (:data:`FINE_CAPS`,
        :data:`FINE_SLICES`): each lane then holds fewer runs, and the runs of a rare
        branch (a lane that stops a scan later, latches another value) keep a box of
        their own further on. Every join is still a hull and every slicing a cover,
        so the fine pass is as sound as the first; it costs more per cell, and runs
        only on the cells the first passes left undecided or ``parks-short`` with an
        undecided criterion (:attr:`fine_pass`)."""
        cfg = ReachConfig(dt=self.dt, t_max=self.t_max, phases=self.phases,
                          laser_abs=self.laser_abs, laser_rel=self.laser_rel,
                          compass=self.compass, odometer_rel=self.odometer_rel)
        if self.noisy:
            cfg = dataclasses.replace(cfg, per_group=NOISY_PER_GROUP, per_pose=NOISY_PER_POSE)
        if fine:
            cfg = dataclasses.replace(cfg, per_group=cfg.per_group * FINE_CAPS,
                                      per_pose=cfg.per_pose * FINE_CAPS,
                                      max_lanes=cfg.max_lanes * FINE_CAPS,
                                      slices=cfg.slices * FINE_SLICES)
        return cfg

    @property
    def batch_cells(self) -> int:
        """Most cells per reach batch (:attr:`chunk`)."""
        if self.chunk:
            return self.chunk
        return CHUNK_NOISY if self.noisy else CHUNK

    @property
    def noisy(self) -> bool:
        """Whether any sensor error is bounded above 0."""
        return bool(self.laser_abs or self.laser_rel or self.compass or self.odometer_rel)

    def uncertainty_json(self) -> dict[str, Any]:
        """The uncertain quantities besides d and p, with their units."""
        return {"start_offset_mm": list(self.start), "start_lateral_mm": list(self.lateral),
                "start_heading_rad": list(self.heading),
                "scan_phases_s": [phase_seconds(m, self.dt) for m in self.phases],
                "laser_error": {"abs_mm": self.laser_abs, "rel": self.laser_rel},
                "compass_error_rad": self.compass, "odometer_scale_error": self.odometer_rel}


@dataclass
class CellVerdict:
    """One decided (or undecided) cell.

    Attributes
    ----------
    box : (d0, d1, p0, p1)
        The cell [mm].
    verdict : str
        One of :data:`VERDICTS`.
    reason : str
        Why (what was proved, what could not be excluded).
    worst : dict
        For ``parks`` and ``parks-short``: each acceptance criterion's metrics as
        ``[lo, hi]`` over every final pose of the cell, and whether it may fail.
    witness : dict or None
        For ``violated``: the run (d, p, start, phase, outcome) and its replay command.
    """

    box: Box
    verdict: str
    reason: str
    worst: dict[str, Any] = field(default_factory=dict)
    witness: dict[str, Any] | None = None

    @property
    def area(self) -> float:
        """[mm^2]"""
        d0, d1, p0, p1 = self.box
        return (d1 - d0) * (p1 - p0)

    def to_json(self) -> dict[str, Any]:
        d0, d1, p0, p1 = self.box
        return {"d_mm": [d0, d1], "p_mm": [p0, p1], "verdict": self.verdict,
                "reason": self.reason, "worst": self.worst, "witness": self.witness}


@dataclass
class CertifyResult:
    """Every cell with its verdict, and how long it took."""

    spec: CertifySpec
    table_id: str
    cells: list[CellVerdict]
    seconds: float
    analysed: int
    notes: list[str] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        """Cells per verdict."""
        return {v: sum(1 for c in self.cells if c.verdict == v) for v in VERDICTS}

    def areas(self) -> dict[str, float]:
        """Area per verdict [mm^2]."""
        return {v: sum(c.area for c in self.cells if c.verdict == v) for v in VERDICTS}

    def decided_fraction(self) -> float:
        """Share of the domain's area with a verdict other than ``unknown``."""
        total = sum(c.area for c in self.cells)
        return 1.0 - self.areas()["unknown"] / total if total else 0.0

    def exit_code(self) -> int:
        """1 when a cell is violated, 3 when one is unknown (and none violated), else 0."""
        counts = self.counts()
        if counts["violated"]:
            return 1
        if counts["unknown"]:
            return 3
        return 0

    @staticmethod
    def from_json(data: dict[str, Any]) -> CertifyResult:
        """The result of :meth:`to_json` (what ``baliza certify --json`` prints).

        Raises ``KeyError``/``TypeError``/``ValueError`` on a malformed document."""
        dt = float(data["dt_s"])
        phases = tuple(0 if ph == 0 else round(float(ph) / dt + 0.5)
                       for ph in data["scan_phases_s"])
        err = data.get("laser_error", {})
        spec = CertifySpec(
            str(data["rules"]), tuple(data["domain"]["d_mm"]), tuple(data["domain"]["p_mm"]),
            cell=float(data["cell_mm"]), min_cell=float(data["min_cell_mm"]),
            start=tuple(data["start_offset_mm"]), phases=phases, dt=dt,
            t_max=float(data["t_max_s"]),
            lateral=tuple(data.get("start_lateral_mm", (0.0, 0.0))),
            heading=tuple(data.get("start_heading_rad", (0.0, 0.0))),
            laser_abs=float(err.get("abs_mm", 0.0)), laser_rel=float(err.get("rel", 0.0)),
            compass=float(data.get("compass_error_rad", 0.0)),
            odometer_rel=float(data.get("odometer_scale_error", 0.0)),
            fine_pass=bool(data.get("fine_pass", True)))
        cells = []
        for c in data["cells"]:
            if c["verdict"] not in VERDICTS:
                raise ValueError(f"unknown verdict {c['verdict']!r}")
            (d0, d1), (p0, p1) = c["d_mm"], c["p_mm"]
            cells.append(CellVerdict((float(d0), float(d1), float(p0), float(p1)),
                                     str(c["verdict"]), str(c["reason"]), c.get("worst") or {},
                                     c.get("witness")))
        return CertifyResult(spec, str(data["table"]), cells, float(data["seconds"]),
                             int(data["cells_analysed"]), list(data.get("notes", [])))

    def to_json(self) -> dict[str, Any]:
        s = self.spec
        return {
            "table": self.table_id, "rules": s.rules,
            "domain": {"d_mm": list(s.d), "p_mm": list(s.p)},
            "cell_mm": s.cell, "min_cell_mm": s.min_cell, "fine_pass": s.fine_pass,
            **s.uncertainty_json(),
            "noise": False, "bounded_errors": s.noisy, "dt_s": s.dt, "t_max_s": s.t_max,
            "seconds": self.seconds, "cells_analysed": self.analysed,
            "counts": self.counts(),
            "area_mm2": self.areas(), "decided_fraction": self.decided_fraction(),
            "exit_code": self.exit_code(), "notes": list(self.notes),
            "cells": [c.to_json() for c in self.cells],
        }


# ------------------------------------------------------------------ analysis
def default_domain(table: Table) -> tuple[tuple[float, float], tuple[float, float]]:
    """The domain of the paper's Fig. 9, as ``baliza sweep`` draws it: d from 0.15 W to
    0.40 W, p from p_min to 2 L [mm] (:func:`verify.sweep.grid.default_ranges`)."""
    from baliza.verify.sweep.grid import default_ranges

    (d_lo, d_hi, _), (p_lo, p_hi, _) = default_ranges(table)
    return (d_lo, d_hi), (p_lo, p_hi)


def analyse_chunk(spec: CertifySpec, boxes: Sequence[Box], fine: bool = False
                  ) -> list[dict[str, Any]]:
    """The reach facts of ``boxes`` as plain dicts (picklable: a worker's job); ``fine``:
    with the fine pass's closed loop (:meth:`CertifySpec.reach_config`)."""
    from baliza.verify.sweep.grid import _table

    table = _table(spec.rules)
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    n = b.shape[0]
    facts = reach(table, Interval.of(b[:, 0], b[:, 1]), Interval.of(b[:, 2], b[:, 3]),
                  Interval.of(np.full(n, spec.start[0]), np.full(n, spec.start[1])),
                  spec.reach_config(fine), lateral=Interval.of(*spec.lateral),
                  heading=Interval.of(*spec.heading),
                  stop_mixed=np.array([bool(split((r[0], r[1], r[2], r[3]), spec.min_cell))
                                      for r in b.tolist()], dtype=bool))
    return [_facts_row(facts, i) for i in range(n)]


def analyse_fine_chunk(spec: CertifySpec, boxes: Sequence[Box]) -> list[dict[str, Any]]:
    """:func:`analyse_chunk` of the fine pass (a worker's job)."""
    return analyse_chunk(spec, boxes, fine=True)


def _facts_row(f: CellFacts, i: int) -> dict[str, Any]:
    return {
        "collide": bool(f.may_collide[i]), "error": bool(f.may_error[i]),
        "parked": bool(f.may_parked[i]), "refused": bool(f.may_refused[i]),
        "timeout": bool(f.may_timeout[i]), "gave_up": bool(f.gave_up[i]),
        "crit_fail": {k: bool(v[i]) for k, v in f.crit_may_fail.items()},
        "crit_pass": {k: bool(v[i]) for k, v in f.crit_may_pass.items()},
        "metrics": {k: [float(f.metric_lo[k][i]), float(f.metric_hi[k][i])]
                    for k in f.metric_lo},
        "contact": [k for k, v in f.contact.items() if v[i]],
        "invariant": [k for k, v in f.invariant.items() if v[i]],
        "stopped": bool(f.stopped[i]), "must_error": bool(f.must_error[i]),
        "notes": list(f.notes),
    }


def classify(row: dict[str, Any], table: Table) -> tuple[str | None, str, bool]:
    """``(verdict or None, reason, worth splitting)`` of one cell's facts.

    ``None``: a contact or error is possible (split, or try it concretely).
    """
    if row["gave_up"]:
        return None, "the reach gave up (too many branches: " + "; ".join(row["notes"]) + ")", \
            True
    if row["must_error"]:  # every run errs: a witness, not a split, decides it
        return None, "a controller error in every run: " + "; ".join(row["notes"]), False
    if row["collide"] or row["error"] or row["invariant"]:
        what = []
        if row["collide"]:
            what.append("a contact with " + ", ".join(row["contact"]))
        if row["error"]:
            what.append("a controller error")
        if row["invariant"]:
            what.append("a failure of invariant " + ", ".join(row["invariant"]))
        return None, " and ".join(what) + " not excluded", True
    if row["stopped"]:
        return None, "both parked and refused runs possible (followed no further: split)", \
            True
    outcomes = [k for k in ("parked", "refused", "timeout") if row[k]]
    if outcomes == ["parked"]:
        failing = [k for k, v in row["crit_fail"].items() if v]
        if not failing:
            return "parks", "every run parks without contact and meets every criterion", False
        return ("parks-short", "every run parks without contact; may miss "
                + ", ".join(failing), False)
    if outcomes == ["refused"]:
        return "refuses", "every run drives to the end of the road without contact", False
    if not outcomes:
        return "safe", "no run reaches an end within the analysis (none touches or errs)", False
    return "safe", "no run touches anything or errs; outcomes " + ", ".join(outcomes), True


def worst_case(row: dict[str, Any], table: Table) -> dict[str, Any]:
    """Per criterion: whether it may fail, and the metrics it reads as [lo, hi]."""
    out: dict[str, Any] = {}
    for c in table.acceptance:
        names = sorted(c.expr.names() & set(row["metrics"]))
        out[c.id] = {"may_fail": row["crit_fail"].get(c.id, False),
                     "metrics": {n: row["metrics"][n] for n in names}}
    return out


def split(box: Box, min_cell: float) -> list[Box]:
    """The four (or two) halves of ``box`` no smaller than ``min_cell`` [mm]; ``[]`` when
    neither side can be halved."""
    d0, d1, p0, p1 = box
    dd = [(d0, (d0 + d1) / 2), ((d0 + d1) / 2, d1)] if (d1 - d0) / 2 >= min_cell - 1e-9 \
        else [(d0, d1)]
    pp = [(p0, (p0 + p1) / 2), ((p0 + p1) / 2, p1)] if (p1 - p0) / 2 >= min_cell - 1e-9 \
        else [(p0, p1)]
    if len(dd) == 1 and len(pp) == 1:
        return []
    return [(a, b, c, e) for a, b in dd for c, e in pp]


def _cells_along(spec: CertifySpec, lo: float, hi: float) -> int:
    return max(1, math.ceil((hi - lo) / spec.cell - 1e-9))


def grid_size(spec: CertifySpec) -> int:
    """How many first cells :func:`grid` makes (without making them).

    >>> grid_size(CertifySpec("paper", (39.0, 104.0), (700.0, 960.0)))
    2704
    """
    return _cells_along(spec, *spec.d) * _cells_along(spec, *spec.p)


def check_grid(spec: CertifySpec) -> None:
    """Raise ``ValueError`` when the first cells alone exceed the budget: every one of
    them is analysed before any verdict, so the excess could only be ``unknown`` (and a
    tiny ``cell`` would exhaust the memory listing them)."""
    n = grid_size(spec)
    if n > spec.budget:
        raise ValueError(f"a cell of {spec.cell:g} mm cuts the domain into {n} cells, more "
                         f"than the budget of {spec.budget} analysed cells: raise the "
                         "budget or the cell")


def grid(spec: CertifySpec) -> list[Box]:
    """The first cells: squares of ``spec.cell`` over the domain (the last ones clipped)."""

    def edges(lo: float, hi: float) -> list[float]:
        n = _cells_along(spec, lo, hi)
        return [lo + i * spec.cell for i in range(n)] + [hi]

    check_grid(spec)
    de, pe = edges(*spec.d), edges(*spec.p)
    return [(de[i], de[i + 1], pe[j], pe[j + 1])
            for i in range(len(de) - 1) for j in range(len(pe) - 1)]


def spread_boxes(spec: CertifySpec, k: int) -> list[Box]:
    """``k`` cells of side ``spec.min_cell`` spread over the domain (the coarse certificate
    of ``baliza verify``): the centres of a ``rows x cols`` grid of the domain, rows
    along d, ``rows = round(sqrt(k * d_span / p_span))`` at least 1, the last row
    shortened so that there are exactly ``k`` cells; every cell snapped inside."""
    if k <= 0:
        return []
    (d0, d1), (p0, p1), side = spec.d, spec.p, spec.min_cell
    rows = max(1, min(k, round(math.sqrt(k * (d1 - d0) / max(p1 - p0, 1e-9)))))
    out: list[Box] = []
    per = math.ceil(k / rows)
    for i in range(rows):
        n = min(per, k - len(out))
        for j in range(n):
            dc = d0 + (i + 0.5) * (d1 - d0) / rows
            pc = p0 + (j + 0.5) * (p1 - p0) / n
            a = min(max(dc - side / 2, d0), max(d0, d1 - side))
            b = min(max(pc - side / 2, p0), max(p0, p1 - side))
            out.append((a, min(a + side, d1), b, min(b + side, p1)))
    return out


# ------------------------------------------------------------------ counterexamples
def witness_errors(spec: CertifySpec, rng: np.random.Generator) -> tuple[str, ...]:
    """Sensor errors of one witness run, as ``--fault`` specs within the bounds: a
    constant bias on every beam of ``-a``, 0 or ``+a`` with ``a = floor(laser_abs)``
    (an integer, so that it commutes with the 1 mm rounding: ``round(r) + a =
    round(r + a)``, and ``|a| <= max(laser_abs, laser_rel r)``), and on the compass of
    ``-c``, 0 or ``+c``. Constant biases are one sequence of errors among those the
    certificate covers; the odometer runs without error."""
    out = []
    a = math.floor(spec.laser_abs)
    if a > 0:
        sign = int(rng.integers(-1, 2))
        if sign:
            out.append(f"S*:bias={sign * a}")
    if spec.compass > 0:
        sign = int(rng.integers(-1, 2))
        if sign:
            out.append(f"heading:bias={sign * spec.compass!r}")
    return tuple(out)


def _scenario(spec: CertifySpec, d: float, p: float, o: float, lat: float, head: float,
              m: int, faults: tuple[str, ...] = ()) -> Any:
    from baliza.verify.closedloop.world import Scenario

    world: dict[str, Any] = {"start_offset": float(o)}
    if lat:
        world["start_lateral"] = lat
    if head:
        world["start_heading"] = head
    return Scenario(float(d), float(p), world=world, dt=spec.dt, t_max=spec.t_max,
                    scan_phase=phase_seconds(m, spec.dt), faults=faults)


def _ranges(spec: CertifySpec, box: Box) -> list[tuple[float, float]]:
    """The ranges of d, p [mm], start [mm], lateral [mm] and heading [rad] in ``box``."""
    d0, d1, p0, p1 = box
    return [(d0, d1), (p0, p1), spec.start, spec.lateral, spec.heading]


def _random_run(spec: CertifySpec, box: Box, rng: np.random.Generator, k: int,
                faults: bool) -> Any:
    """Run ``k`` of a cell: the centre of every range for ``k = 0``, else seeded uniform
    values; the scan phases in turn; errors by :func:`witness_errors` if ``faults``."""
    if k == 0:
        x = [(lo + hi) / 2 for lo, hi in _ranges(spec, box)]
    else:
        x = [float(rng.uniform(lo, hi)) for lo, hi in _ranges(spec, box)]
    d, p, o, lat, head = x
    return _scenario(spec, d, p, o, lat, head, spec.phases[k % len(spec.phases)],
                     witness_errors(spec, rng) if faults else ())


def _moved(spec: CertifySpec, box: Box, sc: Any, rng: np.random.Generator, step: float
           ) -> Any:
    """A noise-free run near ``sc`` in ``box``: each of d, p, start, lateral and heading
    moved by a normal step of ``step`` times its range (kept in the range), the scan
    phase kept."""
    world = sc.world
    x0 = [sc.d, sc.p, float(world["start_offset"]), float(world.get("start_lateral", 0.0)),
          float(world.get("start_heading", 0.0))]
    x = [min(max(v + float(rng.normal()) * step * (hi - lo), lo), hi)
         for v, (lo, hi) in zip(x0, _ranges(spec, box), strict=True)]
    d, p, o, lat, head = x
    return dataclasses.replace(_scenario(spec, d, p, o, lat, head, 0), scan_phase=sc.scan_phase)


def screen(spec: CertifySpec, table: Table, items: Sequence[tuple[Box, int]]
           ) -> list[list[Any]]:
    """Per ``(box, seed)``, the scenarios among the screen's noise-free runs of the batch
    kernel inside the box that end in a collision or a controller error, in their
    order: candidates for :func:`find_witness` to replay in the reference simulator.
    Zero error is within any bounds, so a noise-free run is one of the cell's runs.

    First ``spec.witness_screen`` seeded points, starts and scan phases; then, in the
    cells where none of them collided or erred, ``spec.witness_rounds`` rounds guided
    by the clearance (a falsifier's robustness): :data:`GUIDE_MOVES` runs near each
    of the :data:`GUIDE_BEST` runs of the cell that came closest to an obstacle so
    far (its scan phase kept, every other range moved by a normal step of
    :data:`GUIDE_STEP` of it, shrunk by :data:`GUIDE_SHRINK` each round). The
    clearance is the batch kernel's without its exact bookkeeping: exact within a few
    mm of an obstacle, where it guides."""
    from baliza.sim.batch_result import KIND_NAMES
    from baliza.verify.sweep.batch import simulate_batch

    if spec.witness_screen <= 0 or spec.witness_runs <= 0 or not items:  # none replayed
        return [[] for _ in items]
    scs, owner = [], []
    for j, (box, seed) in enumerate(items):
        rng = np.random.default_rng([seed, 1])
        for k in range(spec.witness_screen):
            scs.append(_random_run(spec, box, rng, k + 1, faults=False))
            owner.append(j)
    out: list[list[Any]] = [[] for _ in items]
    near: list[list[tuple[float, int, Any]]] = [[] for _ in items]  # (clearance, #, run)
    seen = 0  # runs so far: ties of the clearance go to the earlier run
    moves = [np.random.default_rng([seed, 2]) for _box, seed in items]
    for r in range(spec.witness_rounds + 1):
        res = simulate_batch(table, scs, track_clearance=False).result
        clear = (res.min_clearance.min(axis=1) if res.min_clearance.shape[1]
                 else np.full(len(scs), np.inf))
        for sc, j, kind, c in zip(scs, owner, res.kind.tolist(), clear.tolist(), strict=True):
            if KIND_NAMES[int(kind)] in ("collision", "controller_error"):
                out[j].append(sc)
            else:
                near[j].append((c, seen, sc))
            seen += 1
        if r == spec.witness_rounds:
            break
        step = GUIDE_STEP * GUIDE_SHRINK ** r
        scs, owner = [], []
        for j, (box, _seed) in enumerate(items):
            if out[j]:
                continue
            near[j] = sorted(near[j], key=lambda t: (t[0], t[1]))[:GUIDE_BEST]
            for _c, _i, sc in near[j]:
                for _ in range(GUIDE_MOVES):
                    scs.append(_moved(spec, box, sc, moves[j], step))
                    owner.append(j)
        if not scs:
            break
    return out


def find_witness(spec: CertifySpec, table: Table, box: Box, seed: int,
                 candidates: Sequence[Any] = ()) -> dict[str, Any] | None:
    """Reference-simulator runs inside ``box``: the ``candidates`` of :func:`screen`
    first (at most ``spec.witness_runs`` of them), then ``spec.witness_runs`` runs at
    the centre and seeded random points, the scan phases in turn, errors within the
    bounds by :func:`witness_errors`; the first that collides, errs or breaks an
    invariant, or ``None``."""
    rng = np.random.default_rng(seed)
    runs = list(candidates[:spec.witness_runs])
    runs += [_random_run(spec, box, rng, k, faults=True) for k in range(spec.witness_runs)]
    for sc in runs:
        w = _witness(spec, table, sc)
        if w is not None:
            return w
    return None


def _witness(spec: CertifySpec, table: Table, sc: Any) -> dict[str, Any] | None:
    """The witness of the reference run of ``sc`` if it collides, errs or breaks an
    invariant, else ``None``."""
    from baliza.fsm.engine import TableController
    from baliza.verify.closedloop.world import simulate

    ctrl = TableController(table, record=True)
    out = simulate(table, sc, record=False, controller=ctrl)
    broken = _broken_invariant(table, ctrl)
    if out.kind not in ("collision", "controller_error") and broken is None:
        return None
    world = sc.world
    w = {"d_mm": sc.d, "p_mm": sc.p, "start_offset_mm": float(world["start_offset"]),
         "start_lateral_mm": float(world.get("start_lateral", 0.0)),
         "start_heading_rad": float(world.get("start_heading", 0.0)),
         "scan_phase_s": sc.scan_phase, "faults": list(sc.faults), "outcome": out.kind,
         "replay": sc.replay_command(spec.rules)}
    if broken is not None:
        w["invariant"], w["invariant_time_s"] = broken
        if out.kind not in ("collision", "controller_error"):
            w["outcome"] = f"invariant {broken[0]} fails"
    if out.collision is not None:
        w["obstacle"] = out.collision.obstacle
        w["time_s"] = out.collision.t
        w["state"] = out.collision.state
    if out.error:
        w["error"] = out.error
    return w


def _broken_invariant(table: Table, ctrl: Any) -> tuple[str, float] | None:
    """The first invariant that a recorded run of the reference engine breaks, and when
    [s] (every tick after its step: registers, inputs, outputs, state entered)."""
    from baliza.rules.evaluate import EvalError, compile_scalar

    checks = [(i.id, compile_scalar(i.expr), i.states) for i in table.invariants]
    for r in ctrl.trace:
        env = {**table.constants, **r.registers, **r.inputs, "speed": r.speed,
               "steer": r.steer}
        for iid, fn, states in checks:
            if states is not None and r.state not in states:
                continue
            try:
                ok = bool(fn(env))
            except EvalError:
                ok = False
            if not ok:
                return iid, float(r.t)
    return None


def witness_chunk(spec: CertifySpec, items: Sequence[tuple[Box, int]]
                  ) -> list[dict[str, Any] | None]:
    """:func:`find_witness` of each ``(box, seed)`` (picklable: a worker's job)."""
    from baliza.verify.sweep.grid import _table

    table = _table(spec.rules)
    found = screen(spec, table, items)
    return [find_witness(spec, table, box, seed, cand)
            for (box, seed), cand in zip(items, found, strict=True)]


# ------------------------------------------------------------------ the driver
#: ``run(spec, chunks, fn=analyse_chunk)``: ``fn(spec, chunk)`` of every chunk, in order
Runner = Callable[..., Iterator[list[Any]]]


def local_runner(workers: int) -> Runner:
    """Chunks on ``workers`` local processes (in this process for ``workers <= 1``)."""

    def run(spec: CertifySpec, chunks: list[list[Any]],
            fn: Callable[[CertifySpec, Any], list[Any]] = analyse_chunk
            ) -> Iterator[list[Any]]:
        if workers <= 1 or len(chunks) <= 1:
            for ch in chunks:
                yield fn(spec, ch)
            return
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:
            yield from pool.map(fn, [spec] * len(chunks), chunks)

    return run


def dask_runner(scheduler: str | None, workers: int, connect_timeout: float = 10.0) -> Runner:
    """Chunks on a Dask cluster (a new ``LocalCluster`` without ``scheduler``)."""
    from distributed import Client, LocalCluster

    from baliza.verify.sweep.executors import _connect, submit_chunks

    if scheduler is not None:
        _connect(Client, scheduler, connect_timeout).close()

    def run(spec: CertifySpec, chunks: list[list[Any]],
            fn: Callable[[CertifySpec, Any], list[Any]] = analyse_chunk
            ) -> Iterator[list[Any]]:
        cluster: Any = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=max(1, workers), processes=True,
                                   threads_per_worker=1, dashboard_address=None)
            client = Client(cluster)
        else:
            client = _connect(Client, scheduler, connect_timeout)
        try:
            # the workers run this process's table (not the file as they would read it)
            futures = submit_chunks(client, fn, spec, chunks)
            for fut in futures:  # in order: the result does not depend on the cluster
                yield fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    return run


def _chunks(items: list[T], size: int, workers: int, interleave: bool = False
            ) -> list[list[T]]:
    """``items`` in chunks of at most ``size``, about one per worker: consecutive, or
    (``interleave``) chunk ``j`` of ``k`` holding ``items[j::k]``, so that chunks of a
    grid's cells hold alike cells (see :func:`_unchunk`)."""
    per = max(1, min(size, math.ceil(len(items) / max(1, workers))))
    if interleave:
        k = math.ceil(len(items) / per)
        return [items[j::k] for j in range(k)]
    return [items[i:i + per] for i in range(0, len(items), per)]


def _unchunk(parts: list[list[T]]) -> list[T]:
    """The results of interleaved chunks (:func:`_chunks`), one per item, in the items'
    order."""
    out: list[T] = []
    k = len(parts)
    for i in range(sum(len(p) for p in parts)):
        out.append(parts[i % k][i // k])
    return out


def _decided(box: Box, verdict: str, reason: str, row: dict[str, Any], table: Table
             ) -> CellVerdict:
    worst = worst_case(row, table) if verdict in ("parks", "parks-short") else {}
    return CellVerdict(box, verdict, reason, worst)


def _maybe_short(row: dict[str, Any]) -> bool:
    """Whether a criterion of a parking cell may fail and may also pass (undecided, not
    failing in every run): what the fine pass may yet prove."""
    return any(v and row["crit_pass"].get(k, False) for k, v in row["crit_fail"].items())


#: a cell for the fine pass: box, the first passes' reason, and their verdict if they
#: decided it (``parks-short`` with an undecided criterion), kept unless bettered
Again = tuple[Box, str, CellVerdict | None]


def _fine_pass(spec: CertifySpec, table: Table, run: Runner, workers: int,
               cells: list[Again], room: int, done: list[CellVerdict],
               to_try: list[tuple[Box, str]], notes: list[str]) -> int:
    """The fine pass over ``cells`` (as many as the budget's ``room`` allows): each cell
    it decides goes to ``done``, the others (and those left out) to ``to_try``; a cell
    the first passes decided keeps their verdict unless the fine pass proves ``parks``
    (both are sound: the better one stands). Returns the cells analysed."""
    now, left = cells[:max(room, 0)], cells[max(room, 0):]
    for box, reason, first in left:
        if first is not None:
            done.append(first)
        else:
            to_try.append((box, reason))
    if left:
        notes.append(f"budget exhausted: {len(left)} cells not analysed in the fine pass")
    if not now:
        return 0
    parts: list[list[dict[str, Any]]] = []
    note("certify (fine pass)", 0, len(now))
    size = max(1, spec.batch_cells // FINE_CAPS)
    for part in run(spec, _chunks([b for b, _r, _f in now], size, workers, interleave=True),
                    fn=analyse_fine_chunk):
        parts.append(part)
        note("certify (fine pass)", sum(len(p) for p in parts), len(now))
    decided = proved = 0
    for (box, _why, first), row in zip(now, _unchunk(parts), strict=True):
        verdict, reason, _refine = classify(row, table)
        if first is not None:
            better = verdict == "parks"
            proved += better
            done.append(_decided(box, "parks", reason + " (fine pass)", row, table)
                        if better else first)
        elif verdict is None:
            to_try.append((box, reason + ", in the fine pass too,"))
        else:
            decided += 1
            done.append(_decided(box, verdict, reason + " (fine pass)", row, table))
    short = sum(1 for _b, _r, f in now if f is not None)
    notes.append(f"fine pass: {len(now)} cells of the smallest size analysed again with "
                 f"{FINE_CAPS}x the lane caps and {FINE_SLICES}x the slices; "
                 f"{decided} of {len(now) - short} undecided decided"
                 + (f", {proved} of {short} parks-short proved to park meeting every "
                    "criterion" if short else ""))
    return len(now)


def certify(spec: CertifySpec, table: Table, *, runner: Runner | None = None,
            workers: int = 1, boxes: list[Box] | None = None) -> CertifyResult:
    """Certify ``table`` over ``spec``'s domain: every cell gets a verdict (``boxes``:
    these cells instead of the grid of the whole domain).

    Returns
    -------
    CertifyResult
    """
    t0 = time.perf_counter()
    run = runner if runner is not None else local_runner(workers)
    todo = grid(spec) if boxes is None else list(boxes)
    done: list[CellVerdict] = []
    to_try: list[tuple[Box, str]] = []
    again: list[Again] = []  # for the fine pass
    analysed = 0
    notes: list[str] = []
    while todo:
        room = spec.budget - analysed
        if room <= 0:
            done.extend(CellVerdict(b, "unknown", "the budget of "
                                    f"{spec.budget} analysed cells ran out") for b in todo)
            notes.append(f"budget exhausted with {len(todo)} cells left")
            break
        batch, rest = todo[:room], todo[room:]
        parts: list[list[dict[str, Any]]] = []
        note("certify (cells)", 0, len(batch))
        for part in run(spec, _chunks(batch, spec.batch_cells, workers, interleave=True)):
            parts.append(part)
            note("certify (cells)", sum(len(p) for p in parts), len(batch))
        rows = _unchunk(parts)
        analysed += len(batch)
        todo = list(rest)
        for box, row in zip(batch, rows, strict=True):
            verdict, reason, refine = classify(row, table)
            halves = split(box, spec.min_cell) if refine else []
            if halves:
                todo.extend(halves)
            elif verdict is None:
                if refine and spec.fine_pass:
                    again.append((box, reason, None))
                else:
                    to_try.append((box, reason))
            elif verdict == "parks-short" and spec.fine_pass and _maybe_short(row) \
                    and not split(box, spec.min_cell):
                again.append((box, reason, _decided(box, verdict, reason, row, table)))
            else:
                done.append(_decided(box, verdict, reason, row, table))
    if again:
        analysed += _fine_pass(spec, table, run, workers, again, spec.budget - analysed,
                               done, to_try, notes)
    witnesses: list[dict[str, Any] | None] = []
    items = [(box, i) for i, (box, _reason) in enumerate(to_try)]
    if items:
        note("certify (reference runs)", 0, len(items))
        # at most 16 cells per job, about 4 jobs per worker: the workers share them evenly
        for part in run(spec, _chunks(items, 16, 4 * workers), fn=witness_chunk):
            witnesses.extend(part)
            note("certify (reference runs)", len(witnesses), len(items))
    for (box, reason), w in zip(to_try, witnesses, strict=True):
        if w is not None:
            done.append(CellVerdict(box, "violated", f"{w['outcome']} in a reference run "
                                    f"({reason} by the analysis)", witness=w))
        else:
            d0, d1, p0, p1 = box
            size = f"{d1 - d0:.6g} x {p1 - p0:.6g} mm"  # a cell erring in every run is whole
            guided = (f", {spec.witness_rounds} rounds of up to {GUIDE_BEST * GUIDE_MOVES} "
                      "guided by the clearance" if spec.witness_rounds else "")
            done.append(CellVerdict(box, "unknown", f"{reason} in the {size} cell; "
                                    f"{spec.witness_screen} screened runs{guided} and "
                                    f"{spec.witness_runs} reference runs found none"))
    done.sort(key=lambda c: c.box)
    return CertifyResult(spec, table.id, done, time.perf_counter() - t0, analysed, notes)
