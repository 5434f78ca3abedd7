"""The fine pass of ``baliza certify`` and the slicing of a lane at a reading jump: both
sharpen the reach (cells of ``paper-full-lock`` next to its kerb contacts that the
coarser reach left undecided), and the fine pass runs only where it should, within
the budget."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from baliza.rules import load
from baliza.rules.interval import Interval
from baliza.verify.certify.cells import (
    FINE_CAPS,
    FINE_SLICES,
    Box,
    CertifySpec,
    _facts_row,
    analyse_chunk,
    analyse_fine_chunk,
    certify,
    classify,
    phase_seconds,
    witness_chunk,
)
from baliza.verify.certify.reach import CellFacts, ReachConfig, reach
from baliza.verify.closedloop.world import Scenario, simulate

FULL = load("paper-full-lock")
DOMAIN = ((39.0, 104.0), (688.4, 960.0))


def test_the_fine_config_joins_less_and_slices_more() -> None:
    spec = CertifySpec("paper", *DOMAIN)
    base, fine = spec.reach_config(), spec.reach_config(fine=True)
    assert (fine.per_group, fine.per_pose) == (base.per_group * FINE_CAPS,
                                               base.per_pose * FINE_CAPS)
    assert fine.max_lanes == base.max_lanes * FINE_CAPS
    assert fine.slices == base.slices * FINE_SLICES
    assert dataclasses.replace(fine, per_group=base.per_group, per_pose=base.per_pose,
                               max_lanes=base.max_lanes, slices=base.slices) == base
    noisy = CertifySpec("paper", *DOMAIN, laser_abs=10.0)
    assert noisy.reach_config(fine=True).per_group == noisy.reach_config().per_group * FINE_CAPS
    assert ReachConfig().slice_jumps


def _reference_runs_park(box: Box, n: int, seed: int) -> None:
    """``n`` seeded reference runs inside ``box`` (d, p, start, every scan phase in turn)
    all park without contact."""
    rng = np.random.default_rng(seed)
    d0, d1, p0, p1 = box
    for k in range(n):
        d, p, start = rng.uniform(d0, d1), rng.uniform(p0, p1), rng.uniform(239.0, 241.0)
        sc = Scenario(float(d), float(p), world={"start_offset": float(start)},
                      scan_phase=phase_seconds(k % 6, 0.02))
        out = simulate(FULL, sc, record=False)
        assert out.kind == "parked", (d, p, start, k % 6, out.kind)


def test_slicing_at_a_reading_jump_decides_a_cell_next_to_the_kerb_contacts() -> None:
    """At the scan where SR1 passes the front car's corner, the runs that read its far
    side stop a scan later, 10 mm further on: a sliver of the lane's box. Unsliced, that
    branch carries the whole box through both arcs and comes out steeper than any run
    of the cell, near the kerb; sliced, it keeps the part that reads the far side, and
    the cell (its runs at least 6 mm clear of the kerb) is decided."""
    box = (39.0, 40.25, 928.4, 929.65)
    cfg = CertifySpec("paper-full-lock", *DOMAIN).reach_config()

    def facts(c: ReachConfig) -> dict[str, Any]:
        d0, d1, p0, p1 = box
        return _facts_row(reach(FULL, Interval.of([d0], [d1]), Interval.of([p0], [p1]),
                                Interval.of([239.0], [241.0]), c), 0)

    sliced = facts(cfg)
    verdict, reason, _ = classify(sliced, FULL)
    assert verdict == "parks-short", reason
    unsliced = facts(dataclasses.replace(cfg, slice_jumps=False))
    assert unsliced["contact"] == ["kerb"]
    assert classify(unsliced, FULL)[0] is None
    _reference_runs_park(box, 6, seed=1)


def test_the_fine_pass_decides_a_cell_the_first_passes_leave() -> None:
    """A cell of the smallest size where the first pass cannot exclude a kerb contact:
    the fine pass proves it parks, says so in the reason and the notes, and counts the
    cell as analysed twice; reference runs inside it park."""
    box = (41.5, 42.75, 928.4, 929.65)
    spec = CertifySpec("paper-full-lock", *DOMAIN, min_cell=1.25, witness_runs=0)
    first = analyse_chunk(spec, [box])[0]
    assert classify(first, FULL)[0] is None and first["contact"] == ["kerb"]
    result = certify(spec, FULL, boxes=[box])
    (cell,) = result.cells
    assert cell.verdict == "parks-short", cell.reason
    assert cell.reason.endswith("(fine pass)")
    assert result.analysed == 2
    assert result.notes == [f"fine pass: 1 cells of the smallest size analysed again with "
                            f"{FINE_CAPS}x the lane caps and {FINE_SLICES}x the slices; "
                            "1 of 1 undecided decided"]
    assert result.to_json()["fine_pass"] is True
    _reference_runs_park(box, 6, seed=2)


def test_the_fine_pass_proves_a_cell_under_bounded_errors() -> None:
    """Under the datasheet laser bounds and a 0.5 deg compass, a cell of 1.25 mm of
    ``corrected`` at d 39 mm: alone in its batch, the first pass gives up (more than
    the 1000 lanes per cell of the batch); the fine pass, with 8 times the bound,
    proves that it parks meeting every criterion."""
    table = load("corrected")
    box = (39.0, 40.25, 840.9389956114474, 842.1889956114474)
    spec = CertifySpec("corrected", *DOMAIN, laser_abs=10.0, laser_rel=0.01,
                       compass=math.radians(0.5), witness_runs=0)
    result = certify(spec, table, boxes=[box])
    (cell,) = result.cells
    assert cell.verdict == "parks" and cell.reason.endswith("(fine pass)"), cell.reason
    lo, hi = cell.worst["in-row"]["metrics"]["lateral_offset"]
    assert -26.0 <= lo <= hi <= 26.0  # the criterion: |lateral_offset| <= 0.1 W
    assert result.notes[-1].endswith("; 1 of 1 undecided decided")


# ------------------------------------------------------------ the flow, without the reach
def _row(contact: bool, aligned: str = "pass") -> dict[str, Any]:
    """A cell's facts: parking, ``contact`` possible or not, ``aligned`` passing,
    failing in every run (``fail``) or undecided (``maybe``), the other criteria
    passing."""
    f = CellFacts.empty(1, [c.id for c in FULL.acceptance])
    f.may_parked[0] = True
    for c in FULL.acceptance:
        f.crit_may_pass[c.id][0] = not (c.id == "aligned" and aligned == "fail")
    f.crit_may_fail["aligned"][0] = aligned != "pass"
    if contact:
        f.may_collide[0] = True
        f.contact["kerb"][0] = True
    return _facts_row(f, 0)


class _Runner:
    """A runner that answers from tables: the first pass sees the facts of ``first``, else
    a possible contact, the fine pass a possible contact in the cells of
    ``fine_contact``, else parking meeting every criterion; no witness is found."""

    def __init__(self, fine_contact: set[Box],
                 first: dict[Box, dict[str, Any]] | None = None) -> None:
        self.fine_contact = fine_contact
        self.first = first or {}
        self.calls: list[tuple[str, list[Any]]] = []

    def stages(self) -> list[str]:
        """The jobs' functions, consecutive repeats (more chunks) once."""
        out: list[str] = []
        for name, _ in self.calls:
            if not out or out[-1] != name:
                out.append(name)
        return out

    def __call__(self, spec: CertifySpec, chunks: list[list[Any]], fn: Any = analyse_chunk
                 ) -> Iterator[list[Any]]:
        for chunk in chunks:
            self.calls.append((fn.__name__, list(chunk)))
            if fn is analyse_chunk:
                yield [self.first.get(box, _row(True)) for box in chunk]
            elif fn is analyse_fine_chunk:
                yield [_row(box in self.fine_contact) for box in chunk]
            else:
                assert fn is witness_chunk
                yield [None for _ in chunk]


BOXES: list[Box] = [(40.0, 41.25, 900.0, 901.25), (41.25, 42.5, 900.0, 901.25)]


def test_the_fine_pass_runs_on_the_undecided_smallest_cells_only() -> None:
    run = _Runner({BOXES[1]})
    spec = CertifySpec("paper-full-lock", *DOMAIN, cell=1.25, min_cell=1.25)
    result = certify(spec, FULL, runner=run, boxes=list(BOXES))
    assert run.stages() == ["analyse_chunk", "analyse_fine_chunk", "witness_chunk"]
    assert run.calls[1][1] == BOXES
    assert [box for box, _seed in run.calls[2][1]] == [BOXES[1]]
    first, second = result.cells
    assert first.verdict == "parks" and first.reason.endswith("(fine pass)")
    assert second.verdict == "unknown"
    assert second.reason.startswith("a contact with kerb not excluded, in the fine pass "
                                    "too, in the 1.25 x 1.25 mm cell")
    assert result.analysed == 4
    assert result.notes[-1].endswith("; 1 of 2 undecided decided")


def test_no_fine_pass_when_asked_or_beyond_the_budget() -> None:
    spec = CertifySpec("paper-full-lock", *DOMAIN, cell=1.25, min_cell=1.25,
                       fine_pass=False)
    run = _Runner(set())
    result = certify(spec, FULL, runner=run, boxes=list(BOXES))
    assert run.stages() == ["analyse_chunk", "witness_chunk"]
    assert {c.verdict for c in result.cells} == {"unknown"}
    assert result.notes == [] and result.to_json()["fine_pass"] is False
    run = _Runner(set())
    result = certify(dataclasses.replace(spec, fine_pass=True, budget=3), FULL, runner=run,
                     boxes=list(BOXES))
    assert run.stages() == ["analyse_chunk", "analyse_fine_chunk", "witness_chunk"]
    assert run.calls[1][1] == BOXES[:1]
    assert result.analysed == 3
    assert result.notes[0] == "budget exhausted: 1 cells not analysed in the fine pass"


def test_the_fine_pass_may_prove_acceptance_and_never_loses_a_verdict() -> None:
    """Parking cells where a criterion may fail and may pass get the fine pass: one that
    it proves meets every criterion is ``parks``; one where it cannot exclude a
    contact keeps the first passes' sound ``parks-short``. A criterion that fails in
    every run is not worth it."""
    boxes = [*BOXES, (42.5, 43.75, 900.0, 901.25)]
    first = {boxes[0]: _row(False, "maybe"), boxes[1]: _row(False, "maybe"),
             boxes[2]: _row(False, "fail")}
    run = _Runner({boxes[1]}, first)
    spec = CertifySpec("paper-full-lock", *DOMAIN, cell=1.25, min_cell=1.25)
    result = certify(spec, FULL, runner=run, boxes=boxes)
    assert run.stages() == ["analyse_chunk", "analyse_fine_chunk"]
    assert run.calls[1][1] == boxes[:2]
    a, b, c = result.cells
    assert a.verdict == "parks" and a.reason.endswith("(fine pass)")
    assert b.verdict == "parks-short" and b.reason == "every run parks without contact; " \
        "may miss aligned"
    assert c.verdict == "parks-short" and "fine pass" not in c.reason
    assert result.notes == [f"fine pass: 2 cells of the smallest size analysed again with "
                            f"{FINE_CAPS}x the lane caps and {FINE_SLICES}x the slices; "
                            "0 of 0 undecided decided, 1 of 2 parks-short proved to park "
                            "meeting every criterion"]
