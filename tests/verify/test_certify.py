"""``baliza certify``: the enclosures hold what the simulator computes, and the verdicts
hold for the reference runs inside their cells (seeded, small; the big sample is
``benchmarks/bench_certify.py``)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from baliza.main import main
from baliza.rules import bundled_tables, load, load_text
from baliza.rules.interval import Interval
from baliza.rules.model import Table
from baliza.sim import Pose, World
from baliza.sim.sensors import true_ranges
from baliza.sim.vehicle import VehicleParams, step_arc
from baliza.verify.certify import geometry as geo
from baliza.verify.certify.cells import (
    CertifySpec,
    _chunks,
    _unchunk,
    analyse_chunk,
    certify,
    classify,
    grid_size,
    phase_seconds,
    split,
)
from baliza.verify.certify.reach import ReachConfig, reach
from baliza.verify.closedloop.world import Scenario, simulate

VEH = VehicleParams()


def _box(v: float, w: float) -> Interval:
    return Interval.of(np.array([v]), np.array([v + w]))


def test_step_arc_encloses_the_simulator() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        x, y, phi = rng.uniform(-500, 500), rng.uniform(-300, 0), rng.uniform(-0.8, 0.8)
        w = rng.uniform(0, 3, size=3) * [1, 1, 0.01]
        speed = rng.choice([-50.0, 50.0, 100.0])
        steer = rng.uniform(-0.5, 0.5)
        ws = rng.uniform(0, 0.01)
        bx, by, bp = _box(x, w[0]), _box(y, w[1]), _box(phi, w[2])
        nx, ny, nphi, _ = geo.step_arc(bx, by, bp, _box(speed, 0.0), _box(steer, ws), 0.02,
                                       VEH.l)
        for _ in range(5):
            f = rng.uniform(0, 1, size=4)
            pose = Pose(x + f[0] * w[0], y + f[1] * w[1], phi + f[2] * w[2])
            q = step_arc(pose, speed, steer + f[3] * ws, 0.02, VEH)
            assert nx.lo[0] <= q.x <= nx.hi[0]
            assert ny.lo[0] <= q.y <= ny.hi[0]
            assert nphi.lo[0] <= q.phi <= nphi.hi[0]


def _world_rects(d: float, p: float) -> geo.Edges:
    di, pi = _box(d, 0.0), _box(p, 0.0)
    kerb = World.paper(d, p).obstacle("kerb").polygon.bounds
    obst = geo.paper_obstacles(di, pi, VEH.W, VEH.L, 50.0, 150.0, _box(kerb[0], 0.0), kerb[2])
    rects = [geo.Rect(*(Interval(np.broadcast_to(q.lo, (1,)), np.broadcast_to(q.hi, (1,)))
                        for q in (r.x0, r.x1, r.y0, r.y1))) for r in obst.values()]
    return geo.Edges.of(rects)


@pytest.mark.parametrize("beam", ["SF1", "SR1", "SF3", "SR3"])
def test_beam_enclosure_holds_the_ray_cast(beam: str) -> None:
    """Poses along the row and during the maneuver, including corners (reading jumps)."""
    from baliza.sim.sensors import BEAM_ANGLES, scanner_mounts

    rng = np.random.default_rng(2)
    d, p = 65.0, 900.0
    world = World.paper(d, p)
    edges = _world_rects(d, p)
    scanner, ang = BEAM_ANGLES[beam]
    mx, my, _ = scanner_mounts(VEH)[scanner]
    for k in range(150):
        phi0 = 0.0 if k % 3 == 0 else rng.uniform(-0.3, 0.7)
        wphi = 0.0 if k % 3 == 0 else rng.uniform(0, 0.01)
        x0 = rng.uniform(-1400, 500) if k % 3 == 0 else rng.uniform(-900, 100)
        y0 = 0.0 if k % 3 == 0 else rng.uniform(-330, 0)
        wx, wy = rng.uniform(0, 8), (0.0 if k % 3 == 0 else rng.uniform(0, 3))
        bx, by, bp = _box(x0, wx), _box(y0, wy), _box(phi0, wphi)
        import baliza.rules.interval as iv

        c, s = iv.cos(bp), iv.sin(bp)
        ox = bx + c * Interval.point(mx) - s * Interval.point(my)
        oy = by + s * Interval.point(mx) + c * Interval.point(my)
        rb = geo.beam_range(ox, oy, bp + Interval.point(ang), edges)
        cand = [(lo, hi) for lo, hi in zip(rb.cand_lo[0], rb.cand_hi[0], strict=True)
                if np.isfinite(lo)]
        for _ in range(6):
            f = rng.uniform(0, 1, size=3)
            pose = Pose(x0 + f[0] * wx, y0 + f[1] * wy, phi0 + f[2] * wphi)
            r = float(true_ranges(pose, world, VEH, (beam,))[0])
            if math.isinf(r):
                assert not np.isfinite(rb.hi[0]), "no hit, but the enclosure says certain hit"
                continue
            assert any(lo <= r <= hi for lo, hi in cand), (pose, r, cand)


def test_no_contact_where_the_enclosure_clears() -> None:
    rng = np.random.default_rng(3)
    d, p = 50.0, 800.0
    world = World.paper(d, p)
    obst = geo.paper_obstacles(_box(d, 0.0), _box(p, 0.0), VEH.W, VEH.L, 50.0, 150.0,
                               _box(-6000.0, 0.0), 2 * VEH.L + 2000.0)
    cleared = touched = 0
    for _ in range(300):
        x0, y0, phi0 = rng.uniform(-1000, 300), rng.uniform(-400, 0), rng.uniform(-0.3, 0.9)
        wx, wy, wp = rng.uniform(0, 10), rng.uniform(0, 10), rng.uniform(0, 0.02)
        for o in world.obstacles:
            r = obst[o.name]
            rect = geo.Rect(*(Interval(np.broadcast_to(q.lo, (1,)), np.broadcast_to(q.hi, (1,)))
                              for q in (r.x0, r.x1, r.y0, r.y1)))
            may = bool(geo.may_touch(_box(x0, wx), _box(y0, wy), _box(phi0, wp), rect,
                                     VEH.W, VEH.L, VEH.b)[0])
            for _ in range(4):
                f = rng.uniform(0, 1, size=3)
                pose = Pose(x0 + f[0] * wx, y0 + f[1] * wy, phi0 + f[2] * wp)
                hit = shapely.intersects(VEH.footprint(pose), o.polygon)
                touched += hit
                if not may:
                    cleared += 1
                    assert not hit, (pose, o.name)
    assert cleared > 100 and touched > 10  # both sides were exercised


def test_split_halves_down_to_the_minimum() -> None:
    assert len(split((0.0, 10.0, 0.0, 10.0), 2.5)) == 4
    assert split((0.0, 2.5, 0.0, 2.5), 2.5) == []
    assert len(split((0.0, 2.5, 0.0, 10.0), 2.5)) == 2


def test_interleaved_chunks_give_the_results_back_in_order() -> None:
    items = list(range(23))
    for size, workers in ((400, 2), (5, 2), (1, 1), (23, 4), (7, 3)):
        chunks = _chunks(items, size, workers, interleave=True)
        assert max(len(c) for c in chunks) <= size
        assert sorted(x for c in chunks for x in c) == items
        assert _unchunk([[10 * x for x in c] for c in chunks]) == [10 * x for x in items]


def test_the_reach_gives_up_on_the_cells_with_the_most_lanes_only() -> None:
    """Past ``max_lanes`` per cell of the batch, the cells with the most lanes are given
    up (unknown, with the reason) and the others are followed to the end, their facts
    those of a reach without the bound."""
    table = load("paper")
    # a cell that refuses (25 lanes at step 711, searching again) and one at the
    # park/refuse edge (both outcomes)
    b = np.array([[60.0, 62.5, 700.0, 702.5], [61.25, 62.5, 800.0, 801.25]])
    args = (table, Interval.of(b[:, 0], b[:, 1]), Interval.of(b[:, 2], b[:, 3]),
            Interval.of(np.full(2, 239.0), np.full(2, 241.0)))
    free = reach(*args, ReachConfig())
    bound = reach(*args, ReachConfig(max_lanes=16))
    assert not free.gave_up.any()
    assert bound.gave_up.tolist() == [True, False]
    assert bound.notes == ["more than 16 lanes per cell of the batch on average at step 711: "
                           "gave up on the 1 cell(s) with the most (up to 25 lanes)"]
    for name in ("may_collide", "may_error", "may_parked", "may_refused", "may_timeout"):
        assert getattr(bound, name)[1] == getattr(free, name)[1], name
    assert bound.may_parked[1] and bound.may_refused[1]
    for m in bound.metric_lo:
        assert bound.metric_lo[m][1] == free.metric_lo[m][1]
        assert bound.metric_hi[m][1] == free.metric_hi[m][1]
    row = {"gave_up": True, "notes": bound.notes}
    verdict, reason, _ = classify(row, table)
    assert verdict is None and "the reach gave up" in reason and "step 711" in reason


PHASES = (0, 2, 5)


def test_decided_cell_agrees_with_reference_runs() -> None:
    """A cell of the paper table far from the edge: proved free of contact and always
    parking; random reference runs inside it (d, p, start, scan phase) all park."""
    spec = CertifySpec("paper", (60.0, 62.0), (900.0, 902.0), cell=2.0, min_cell=2.0,
                       phases=PHASES)
    table = load("paper")
    row = analyse_chunk(spec, [(60.0, 62.0, 900.0, 902.0)])[0]
    verdict, reason, _ = classify(row, table)
    assert verdict == "parks-short", reason     # the paper ends about 4 deg from parallel
    assert row["crit_fail"]["aligned"]
    rng = np.random.default_rng(4)
    for k in range(5):
        d, p = rng.uniform(60, 62), rng.uniform(900, 902)
        start = rng.uniform(*spec.start)
        phase = phase_seconds(PHASES[k % len(PHASES)], spec.dt)
        out = simulate(table, Scenario(d, p, world={"start_offset": start}, scan_phase=phase),
                       record=False)
        assert out.kind == "parked", (d, p, start, phase, out.kind)
        h = math.degrees(out.metrics.heading_error)
        lo, hi = (math.degrees(v) for v in row["metrics"]["heading_error"])
        assert lo <= h <= hi


def _weakened() -> str:
    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    assert "when: R >= R_min\n" in text and "when: R < R_min\n" in text
    return (text.replace("when: R >= R_min\n", "when: R >= 0.9 * R_min\n")
            .replace("when: R < R_min\n", "when: R < 0.9 * R_min\n"))


def test_weakened_refusal_is_violated_never_parks(tmp_path: Path) -> None:
    """R >= 0.9 R_min: the car starts arcs it cannot steer; the certificate finds the
    collision in the reference simulator and the replay command reproduces it."""
    path = tmp_path / "weak.yaml"
    path.write_text(_weakened(), encoding="utf-8")
    table = load_text(_weakened(), str(path))
    spec = CertifySpec(str(path), (60.0, 65.0), (770.0, 775.0), cell=5.0, min_cell=5.0,
                       phases=(0,), witness_runs=2)
    result = certify(spec, table)
    verdicts = {c.verdict for c in result.cells}
    assert "parks" not in verdicts and "parks-short" not in verdicts
    assert verdicts == {"violated"}
    w = result.cells[0].witness
    assert w is not None and w["invariant"] in ("steer-limit", "arcs-feasible")
    assert result.exit_code() == 1
    # the replay command reproduces the collision in the reference simulator
    argv = w["replay"].split()[1:]
    assert argv[0] == "sim"
    assert main([*argv, "--json"]) == 0


def _edited_paper(tmp_path: Path, name: str, old: str, new: str) -> tuple[Path, Table]:
    """``paper`` with its first ``old`` replaced by ``new``, written to ``name`` and
    loaded."""
    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    assert old in text
    text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path, load_text(text, str(path))


def test_flipped_arc_sign_never_parks(tmp_path: Path) -> None:
    path, table = _edited_paper(tmp_path, "flipped.yaml", "steer: -atan(l / R)",
                                "steer: atan(l / R)")
    spec = CertifySpec(str(path), (60.0, 65.0), (900.0, 905.0), cell=5.0, min_cell=5.0,
                       phases=(0,), witness_runs=2)
    result = certify(spec, table)
    for c in result.cells:
        assert c.verdict not in ("parks", "parks-short"), c
        if c.verdict == "violated":
            assert c.witness is not None
            sc = Scenario(c.witness["d_mm"], c.witness["p_mm"],
                          world={"start_offset": c.witness["start_offset_mm"]},
                          scan_phase=c.witness["scan_phase_s"])
            assert simulate(table, sc, record=False).kind == c.witness["outcome"]


def test_cli_certify_json_sarif_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    sarif, plot = tmp_path / "c.sarif", tmp_path / "c.png"
    rc = main(["certify", "paper", "--d", "60:62", "--p", "900:902", "--cell", "2",
               "--min-cell", "2", "--scan-phase", "0:0.001", "--workers", "1", "--json",
               "--sarif", str(sarif), "--plot", str(plot)])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 == data["exit_code"]
    assert data["counts"]["parks-short"] == 1 and data["decided_fraction"] == 1.0
    assert data["scan_phases_s"] == [0.0, 0.01]
    cell = data["cells"][0]
    assert cell["worst"]["aligned"]["may_fail"] is True
    assert json.loads(sarif.read_text())["runs"][0]["results"] == []
    assert plot.stat().st_size > 0


@pytest.mark.parametrize("argv", [["--d", "5"], ["--d", "9:3"], ["--cell", "-1"],
                                  ["--scan-phase", "0:0.5"], ["--min-cell", "20"],
                                  ["--scheduler", "x:1"], ["--laser-error", "x"],
                                  ["--laser-error", "10,1.5"], ["--laser-error", "-1"],
                                  ["--compass-error", "-0.5"], ["--odometer-error", "nan"],
                                  ["--start-heading=-50:0"], ["--start-lateral=3:1"],
                                  ["--start-lateral", "a:b"],
                                  ["--cell", "0.0001", "--min-cell", "0.0001", "--budget", "3"],
                                  ["--witness-screen", "20000"], ["--witness-screen", "-1"],
                                  ["--witness-rounds", "-1"], ["--witness-rounds", "101"]])
def test_cli_certify_bad_options_exit_2(argv: list[str]) -> None:
    assert main(["certify", "paper", *argv]) == 2


def test_an_input_the_simulator_does_not_provide_is_a_replayed_violation(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A table declaring an input besides the six beams, the compass and the odometer
    is valid, but the engine fails on the first tick of every run (no reading for it):
    every cell is violated, without splitting, with a replayed controller error (it
    was an internal error, exit 4)."""
    path, table = _edited_paper(tmp_path, "extra-input.yaml", "\ninputs:\n",
                                "\ninputs:\n  SX9: {range: [20, 4000], unit: mm}\n")
    spec = CertifySpec(str(path), (60.0, 62.5), (900.0, 905.0), cell=2.5, min_cell=1.25,
                       witness_runs=2)
    res = certify(spec, table)
    assert res.analysed == 2 and [c.verdict for c in res.cells] == ["violated"] * 2
    w = res.cells[0].witness
    assert w is not None and w["outcome"] == "controller_error"
    assert "missing input 'SX9'" in w["error"] and "SX9" in res.cells[0].reason
    sc = Scenario(w["d_mm"], w["p_mm"], world={"start_offset": w["start_offset_mm"]},
                  scan_phase=w["scan_phase_s"])
    assert simulate(table, sc, record=False).kind == "controller_error"
    assert main(["certify", str(path), "--d", "60:62.5", "--p", "900:902.5",
                 "--workers", "1"]) == 1
    assert "replay: baliza sim" in capsys.readouterr().out
    # with no reference run there is no witness: unknown, the cell named at its size
    # (never split, so larger than --min-cell)
    blind = certify(dataclasses.replace(spec, witness_runs=0), table, boxes=[res.cells[0].box])
    (cell,) = blind.cells
    assert cell.verdict == "unknown" and "in the 2.5 x 2.5 mm cell; " in cell.reason


def test_a_grid_beyond_the_budget_is_refused_before_it_is_built(
        capsys: pytest.CaptureFixture[str]) -> None:
    """A cell of 0.1 um over the paper domain is 1.8e12 first cells: refused with the
    count, instead of listing them (which exhausted the memory)."""
    assert main(["certify", "paper", "--cell", "0.0001", "--min-cell", "0.0001"]) == 2
    err = capsys.readouterr().err
    assert "cuts the domain into 1765147150000 cells" in err and "--budget 5000" in err
    spec = CertifySpec("paper", (60.0, 65.0), (900.0, 905.0), budget=3)
    assert grid_size(spec) == 4
    with pytest.raises(ValueError, match="4 cells, more than the budget of 3"):
        certify(spec, load("paper"))


def test_narrowing_is_exact_at_a_comparison_and_slack_below_a_sum() -> None:
    """A guard ``R >= R_min`` that held narrows R to ``[R_min, hi]`` exactly (the floats
    are compared as they are); ``odometer - x_gap >= p_min`` narrows ``x_gap`` through
    the subtraction, with a slack for the rounding of the scalar difference."""
    from baliza.rules.interval import narrow_guard

    table = load("paper")
    guards = {tr.id: tr.guard for tr in table.transitions}
    consts = {k: Interval.point(v) for k, v in table.constants.items()}
    r_min = table.constants["R_min"]
    env = {**consts, "R": Interval.of([570.0, 500.0], [590.0, 585.0])}
    out = narrow_guard(guards["S3.go"], True, env, {"R"})
    assert out["R"].lo.tolist() == [r_min, r_min] and out["R"].hi.tolist() == [590.0, 585.0]
    out = narrow_guard(guards["S3.go"], False, env, {"R"})
    assert out["R"].hi.tolist() == [r_min, r_min] and out["R"].lo.tolist() == [570.0, 500.0]
    p_min = table.constants["p_min"]
    env = {**consts, "odometer": Interval.of([1000.0], [1000.0]),
           "x_gap": Interval.of([0.0], [400.0]), "SF1": Interval.of([100.0], [100.0])}
    out = narrow_guard(guards["S1.gap-found"], True, env, {"x_gap"})
    hi = float(out["x_gap"].hi[0])
    assert 1000.0 - p_min < hi <= 1000.0 - p_min + 1e-8


def test_a_mixed_cell_that_can_be_split_is_followed_no_further() -> None:
    """A 2.5 mm cell on the park/refuse edge: once a parked and a refused run are both
    possible the reach stops following it (it is to be split anyway) and the cell is
    classified "split" (at the minimum cell size it is followed to the end: the edge
    cells of ``test_certify_soundness``)."""
    table = load("paper")
    box = (61.25, 62.5, 800.0, 801.25)
    spec = CertifySpec("paper", (61.25, 62.5), (800.0, 801.25), cell=1.25, min_cell=0.625)
    (row,) = analyse_chunk(spec, [box])
    assert row["stopped"] and row["parked"] and row["refused"] and not row["collide"]
    verdict, reason, refine = classify(row, table)
    assert verdict is None and refine and "split" in reason
