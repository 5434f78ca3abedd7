"""The certificate against the reference simulator: thousands of random runs inside the
decided cells (random d, p, start position and scan phase) end as their cell's verdict
says, and every counterexample replays, on the bundled tables and on seeded mutants of
them. A seeded sample; ``benchmarks/bench_certify.py`` runs the big one (and
``benchmarks/bench_mutants.py`` the certificate on the whole mutation corpus)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from baliza.fsm.engine import TableController
from baliza.rules import RuleError, RuleErrors, bundled_tables, load, load_text
from baliza.rules.model import Table
from baliza.rules.mutate import mutants
from baliza.sim.batch_result import KIND_NAMES
from baliza.sim.protocol import BEAMS
from baliza.verify.certify.cells import (
    CellVerdict,
    CertifyResult,
    CertifySpec,
    _broken_invariant,
    certify,
    phase_seconds,
    screen,
    spread_boxes,
    witness_chunk,
    witness_errors,
)
from baliza.verify.closedloop.world import Scenario, simulate
from baliza.verify.sweep.batch import simulate_batch

METRICS = ("heading_error", "lateral_offset", "gap_front", "gap_rear", "centring_error")

#: what a run of a cell with this verdict may end as
ALLOWED = {"parks": {"parked"}, "parks-short": {"parked"}, "refuses": {"refused"},
           "safe": {"parked", "refused", "timeout"}}


def _phase(rng: np.random.Generator) -> float:
    """A scan phase in (0, 0.1) s away from the multiples of the step (the certificate
    leaves out phases within 1e-7 s of them), or 0 (a scan at the start)."""
    if rng.random() < 0.15:
        return 0.0
    while True:
        ph = float(rng.uniform(0.0, 0.1))
        if abs(ph / 0.02 - round(ph / 0.02)) * 0.02 > 1e-6:
            return ph


def _agrees(cell: CellVerdict, kind: str, metrics: dict[str, float], passed: bool) -> str:
    """Empty if a run ending so agrees with the cell's verdict, else why not."""
    if kind not in ALLOWED[cell.verdict]:
        return f"{kind} in a {cell.verdict} cell"
    if cell.verdict == "parks" and not passed:
        return "missed acceptance in a parks cell"
    for crit in cell.worst.values():
        for name, (lo, hi) in crit["metrics"].items():
            if not lo <= metrics[name] <= hi:
                return f"{name} = {metrics[name]!r} outside the certified [{lo!r}, {hi!r}]"
    return ""


#: two cells that refuse (R < R_min) and two that park, of the paper table at d = 60 mm
BOXES = [(60.0, 62.5, 700.0, 702.5), (60.0, 62.5, 702.5, 705.0),
         (60.0, 62.5, 900.0, 902.5), (62.5, 65.0, 900.0, 902.5)]


def _runs_agree(cells: list[CellVerdict], spec: CertifySpec, n: int, seed: int,
                table: Table | None = None) -> None:
    """``n`` batch-kernel runs of ``table`` (default ``paper``) at random points, starts
    and phases of the decided ``cells``, each ending as its cell's verdict allows."""
    decided = [c for c in cells if c.verdict in ALLOWED]
    rng = np.random.default_rng(seed)
    scs, owner = [], []
    for k in range(n):
        cell = decided[k % len(decided)]
        d0, d1, p0, p1 = cell.box
        scs.append(Scenario(float(rng.uniform(d0, d1)), float(rng.uniform(p0, p1)),
                            world={"start_offset": float(rng.uniform(*spec.start))},
                            scan_phase=_phase(rng)))
        owner.append(cell)
    run = simulate_batch(table if table is not None else load("paper"), scs,
                         track_clearance=False)
    res = run.result
    bad = []
    for i, (sc, cell) in enumerate(zip(scs, owner, strict=True)):
        kind = KIND_NAMES[int(res.kind[i])]
        metrics = {n: float(getattr(res, n)[i]) for n in METRICS}
        why = _agrees(cell, kind, metrics, bool(run.passed[i]))
        if why:
            bad.append((sc.d, sc.p, sc.world, sc.scan_phase, why))
    assert not bad, bad[:5]


def test_two_thousand_reference_runs_agree() -> None:
    spec = CertifySpec("paper", (60.0, 65.0), (700.0, 905.0), cell=2.5, min_cell=2.5,
                       witness_runs=2, chunk=len(BOXES))
    cells = certify(spec, load("paper"), boxes=BOXES).cells
    kinds = {c.verdict for c in cells}
    # both sides of the edge are proved, or the test would check little
    assert "refuses" in kinds and kinds & {"parks", "parks-short"}, [c.reason for c in cells]
    _runs_agree(cells, spec, 2000, seed=11)


#: 1.25 mm cells of paper at the park/refuse edge (p*(61.25) ~ 802 mm): refused just
#: below the band where the latched gap (quantised by the scans) may fall on either
#: side of R_min, parked and refused runs inside it, parked above
EDGE = [(61.25, 62.5, 793.75, 795.0), (61.25, 62.5, 800.0, 801.25),
        (61.25, 62.5, 807.5, 808.75), (61.25, 62.5, 813.75, 815.0)]


def test_cells_at_the_edge_agree_with_reference_runs() -> None:
    """Where the refusal guard ``R >= R_min`` is undecided over a cell, the lanes that
    fire it are narrowed to ``R >= R_min`` exactly (no slack: the scalar backend
    compares the floats exactly), so the arcs' invariant ``R >= R_min`` is proved and
    the mixed cells are ``safe``. 1200 reference runs agree with every verdict."""
    spec = CertifySpec("paper", (61.25, 62.5), (793.75, 815.0), cell=1.25, min_cell=1.25,
                       witness_runs=2, chunk=len(EDGE))
    cells = certify(spec, load("paper"), boxes=EDGE).cells
    assert [c.verdict for c in cells] == ["refuses", "safe", "safe", "parks-short"], \
        [c.reason for c in cells]
    assert all("parked, refused" in c.reason for c in cells[1:3])
    _runs_agree(cells, spec, 1200, seed=13)


def test_start_pose_and_bounded_errors() -> None:
    """A cell proved for a start offset laterally and in heading, with laser and compass
    errors: reference runs with starts inside the ranges and constant biases at the
    bounds (``witness_errors``) agree with it."""
    spec = CertifySpec("paper", (60.0, 62.5), (900.0, 902.5), cell=2.5, min_cell=2.5,
                       witness_runs=2, lateral=(-1.0, 1.0), laser_abs=1.0,
                       compass=math.radians(0.05))
    table = load("paper")
    res = certify(spec, table)
    (cell,) = res.cells
    assert cell.verdict in ALLOWED, cell.reason
    data = res.to_json()
    assert data["bounded_errors"] and data["laser_error"] == {"abs_mm": 1.0, "rel": 0.0}
    assert CertifyResult.from_json(data).to_json() == data
    rng = np.random.default_rng(12)
    for _ in range(24):
        world = {"start_offset": float(rng.uniform(*spec.start)),
                 "start_lateral": float(rng.uniform(*spec.lateral))}
        sc = Scenario(float(rng.uniform(60.0, 62.5)), float(rng.uniform(900.0, 902.5)),
                      world=world, scan_phase=_phase(rng), faults=witness_errors(spec, rng))
        out = simulate(table, sc, record=False)
        metrics = {n: float(getattr(out.metrics, n)) for n in METRICS}
        why = _agrees(cell, out.kind, metrics, out.acceptance.passed)
        assert not why, (sc, why)


def _error_sequence(spec: CertifySpec, rng: np.random.Generator, t_end: float = 50.0
                    ) -> tuple[str, ...]:
    """Errors within the bounds that change during the run, as ``--fault`` specs: per
    beam and for the compass, four time windows (cut at seeded times in 0..``t_end``
    [s]), each with its own seeded bias, an integer in [-a, a] [mm] with ``a =
    floor(laser_abs)`` for a beam (it commutes with the 1 mm rounding) and uniform in
    [-c, c] [rad] for the compass. The certificate covers every such sequence (these
    biases try the absolute part of a laser bound only: the relative part above 1 m,
    ``laser_rel``, allows more there, which no bias of the fault vocabulary follows)."""
    a = math.floor(spec.laser_abs)
    out = []
    for sensor in (*BEAMS, "heading"):
        cuts = [0.0, *sorted(float(t) for t in rng.uniform(0.0, t_end, 3))]
        for j, t0 in enumerate(cuts):
            window = f"@{t0!r}-{cuts[j + 1]!r}" if j + 1 < len(cuts) else f"@{t0!r}-"
            bias = (repr(float(rng.uniform(-spec.compass, spec.compass))) if sensor == "heading"
                    else str(int(rng.integers(-a, a + 1))))
            out.append(f"{sensor}:bias={bias}{window}")
    return tuple(out)


def test_corrected_parks_under_the_datasheet_bounds() -> None:
    """A 1.25 mm cell of ``corrected`` well above p*(d) is proved to park, meeting
    acceptance, under the datasheet laser bounds (10 mm below 1 m, 1 % above) and a
    compass error of 0.5 deg: reference runs at random points, starts and phases, with
    errors that change during the run within those bounds (:func:`_error_sequence`:
    laser biases within the 10 mm part of the bound), all park and meet acceptance,
    their metrics within the certified worst case."""
    box = (60.0, 61.25, 900.0, 901.25)
    spec = CertifySpec("corrected", box[:2], box[2:], cell=1.25, min_cell=1.25,
                       witness_runs=2, laser_abs=10.0, laser_rel=0.01,
                       compass=math.radians(0.5))
    table = load("corrected")
    (cell,) = certify(spec, table).cells
    assert cell.verdict == "parks", cell.reason
    rng = np.random.default_rng(21)
    for _ in range(30):
        sc = Scenario(float(rng.uniform(*box[:2])), float(rng.uniform(*box[2:])),
                      world={"start_offset": float(rng.uniform(*spec.start))},
                      scan_phase=_phase(rng), faults=_error_sequence(spec, rng))
        out = simulate(table, sc, record=False)
        metrics = {n: float(getattr(out.metrics, n)) for n in METRICS}
        why = _agrees(cell, out.kind, metrics, out.acceptance.passed)
        assert not why, (sc, why)


#: a 1.25 mm cell of paper-full-lock next to its kerb contacts: 5 of 128 noise-free runs
#: touch the kerb, the centre and a seeded random run do not
KERB_CELL = (45.25, 46.5, 945.9389956114474, 947.1889956114474)


def test_the_batch_screen_finds_a_witness_the_reference_runs_miss() -> None:
    """The screen's candidates lie in the cell, every one collides or errs in the
    batch kernel, and the first replays as a kerb contact in the reference simulator
    (the witness); without the screen, two reference runs find none."""
    table = load("paper-full-lock")
    spec = CertifySpec("paper-full-lock", (39.0, 104.0), (688.4, 960.0), witness_runs=2)
    (cand,) = screen(spec, table, [(KERB_CELL, 0)])
    assert 0 < len(cand) < spec.witness_screen
    d0, d1, p0, p1 = KERB_CELL
    for sc in cand:
        assert d0 <= sc.d <= d1 and p0 <= sc.p <= p1 and not sc.faults
        assert spec.start[0] <= sc.world["start_offset"] <= spec.start[1]
    kinds = simulate_batch(table, cand, track_clearance=False).result.kind
    assert {KIND_NAMES[int(k)] for k in kinds} <= {"collision", "controller_error"}
    (w,) = witness_chunk(spec, [(KERB_CELL, 0)])
    assert w is not None and w["outcome"] == "collision" and w["obstacle"] == "kerb"
    assert (w["d_mm"], w["p_mm"]) == (cand[0].d, cand[0].p)
    out = simulate(table, cand[0], record=False)
    assert out.kind == "collision" and out.collision is not None
    assert out.collision.obstacle == "kerb"
    bare = dataclasses.replace(spec, witness_screen=0)
    assert witness_chunk(bare, [(KERB_CELL, 0)]) == [None]
    # nothing to replay: no screen either
    assert screen(dataclasses.replace(spec, witness_runs=0), table, [(KERB_CELL, 0)]) == [[]]


#: a 1.25 mm cell of paper-full-lock that the first passes and the fine pass leave
#: with a possible kerb contact: with seed 2, none of the 128 screened runs touches it
GUIDED_CELL = (50.25, 51.5, 948.4389956114474, 949.6889956114474)


def test_the_guided_rounds_find_a_contact_the_screen_misses() -> None:
    """The rounds guided by the clearance move towards the kerb from the runs that came
    closest: their candidates lie in the cell and collide in the batch kernel, and
    one replays as a kerb contact in the reference simulator; without the rounds, the
    same seed finds none."""
    table = load("paper-full-lock")
    spec = CertifySpec("paper-full-lock", (39.0, 104.0), (688.4, 960.0))
    plain = dataclasses.replace(spec, witness_rounds=0)
    assert screen(plain, table, [(GUIDED_CELL, 2)]) == [[]]
    assert witness_chunk(plain, [(GUIDED_CELL, 2)]) == [None]
    (cand,) = screen(spec, table, [(GUIDED_CELL, 2)])
    assert cand
    d0, d1, p0, p1 = GUIDED_CELL
    for sc in cand:
        assert d0 <= sc.d <= d1 and p0 <= sc.p <= p1 and not sc.faults
        assert spec.start[0] <= sc.world["start_offset"] <= spec.start[1]
        assert sc.scan_phase in [phase_seconds(m, spec.dt) for m in spec.phases]
    kinds = simulate_batch(table, cand, track_clearance=False).result.kind
    assert {KIND_NAMES[int(k)] for k in kinds} == {"collision"}
    (w,) = witness_chunk(spec, [(GUIDED_CELL, 2)])
    assert w is not None and w["outcome"] == "collision" and w["obstacle"] == "kerb"
    argv = w["replay"].split()[1:]
    sc = Scenario(w["d_mm"], w["p_mm"], world={"start_offset": w["start_offset_mm"]},
                  scan_phase=w["scan_phase_s"])
    assert argv[0] == "sim" and simulate(table, sc, record=False).kind == "collision"


def test_witness_errors_stay_within_the_bounds() -> None:
    spec = CertifySpec("paper", (60.0, 62.5), (900.0, 902.5), laser_abs=10.7,
                       compass=math.radians(0.5))
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(50):
        for f in witness_errors(spec, rng):
            sensor, value = f.split(":bias=")
            seen.add(f)
            if sensor == "S*":
                assert abs(int(value)) == 10        # an integer <= the bound
            else:
                assert sensor == "heading" and abs(float(value)) == spec.compass
    assert len(seen) == 4                           # both signs of both sensors


def test_spread_boxes_inside_the_domain() -> None:
    spec = CertifySpec("paper", (39.0, 104.0), (688.4, 960.0), min_cell=2.5)
    for k in (1, 4, 7, 12):
        boxes = spread_boxes(spec, k)
        assert len(boxes) == k == len(set(boxes))
        for d0, d1, p0, p1 in boxes:
            assert 39.0 <= d0 < d1 <= 104.0 and 688.4 <= p0 < p1 <= 960.0
            assert d1 - d0 == pytest.approx(2.5) and p1 - p0 == pytest.approx(2.5)
    assert spread_boxes(spec, 0) == []


def _mutant_sample(k: int, seed: int) -> list[tuple[str, str]]:
    """``k`` seeded mutants of the bundled tables (``rules.mutate``, 20 per table) that
    load: ``(id, text)``."""
    import random

    pool = []
    for name, path in sorted(bundled_tables().items()):
        text = Path(path).read_text(encoding="utf-8")
        for i, m in enumerate(mutants(text, 20, seed=seed)):
            try:
                load_text(m.text, f"{name}-{i}.yaml")
            except (RuleError, RuleErrors):
                continue
            pool.append((f"{name}-{i}-{m.operator}-line{m.line}", m.text))
    return random.Random(seed).sample(pool, k)


def _mutant(table: str, operator: str, line: int) -> tuple[str, str]:
    """The mutant of the test corpus (100 per table, seed 1) made by ``operator`` at
    ``line``."""
    text = Path(bundled_tables()[table]).read_text(encoding="utf-8")
    (m,) = [m for m in mutants(text, 100, seed=1) if (m.operator, m.line) == (operator, line)]
    return f"{table}-{operator}-line{line}", m.text


#: a random sample, and a mutant whose parking cell is violated: corrected with the
#: invariant ``parked-stopped`` read as ``speed == (-1)``
MUTANTS = _mutant_sample(3, 7) + [_mutant("corrected", "perturb-number", 194)]
VIOLATED = {MUTANTS[-1][0]}
#: one cell that refuses and one that parks on the bundled tables (d = 60 mm)
MUTANT_BOXES = [(60.0, 62.5, 700.0, 702.5), (60.0, 62.5, 900.0, 902.5)]


@pytest.mark.slow
@pytest.mark.parametrize(("ident", "text"), MUTANTS, ids=[m[0] for m in MUTANTS])
def test_certificates_of_mutants_agree_with_their_runs(ident: str, text: str,
                                                        tmp_path: Path) -> None:
    """On tables we did not write (seeded mutants: operators swapped, numbers perturbed,
    transitions deleted, ...): every decided cell agrees with 300 batch-kernel runs
    of the mutant, and every violated cell's witness ends so again in the reference
    simulator."""
    path = tmp_path / f"{ident}.yaml"
    path.write_text(text, encoding="utf-8")
    table = load_text(text, str(path))
    spec = CertifySpec(str(path), (60.0, 62.5), (700.0, 902.5), cell=2.5, min_cell=2.5,
                       witness_runs=4, chunk=len(MUTANT_BOXES))
    cells = certify(spec, table, boxes=MUTANT_BOXES).cells
    assert len(cells) == len(MUTANT_BOXES)
    if ident in VIOLATED:
        assert any(c.verdict == "violated" for c in cells), [c.reason for c in cells]
    if any(c.verdict in ALLOWED for c in cells):
        _runs_agree(cells, spec, 300, seed=17, table=table)
    for c in cells:
        if c.verdict == "violated":
            w = c.witness
            assert w is not None
            sc = Scenario(w["d_mm"], w["p_mm"], world={"start_offset": w["start_offset_mm"]},
                          scan_phase=w["scan_phase_s"])
            ctrl = TableController(table, record=True)
            out = simulate(table, sc, record=False, controller=ctrl)
            if "invariant" in w:
                assert _broken_invariant(table, ctrl) == (w["invariant"], w["invariant_time_s"])
            else:
                assert out.kind == w["outcome"], (w, out.kind)
