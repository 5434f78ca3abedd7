"""How the certificate's reach joins lanes: live registers, pose-aware joins, the cap.

A join is always a hull (sound); these tests check that it joins only where little
is lost, and that the precision it keeps decides cells that a coarser join left
unknown (a kerb contact not excluded).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from baliza.rules import load
from baliza.rules.interval import Interval
from baliza.verify.certify.cells import CertifySpec, analyse_chunk, classify, phase_seconds
from baliza.verify.certify.reach import ReachConfig, _Compiled, _Lanes, _Reach
from baliza.verify.closedloop.world import Scenario, simulate


def _live(table: str) -> dict[str, list[str]]:
    c = _Compiled(load(table))
    return {s: sorted(r for j, r in enumerate(c.regs) if c.live[c.code[s], j])
            for s in c.states}


def test_live_registers_of_corrected() -> None:
    """Hand-derived from the table: ``x_gap`` is read in MEASURE only; POSITION's
    ``S2.stop`` reads ``d1`` and ``p`` (its ``R := ...`` reads the ``d`` and ``q`` it has
    just assigned); the arcs read ``R``, ``q``, ``o_I``; nothing after ARC2 reads a
    register."""
    assert _live("corrected") == {
        "SEARCH": [], "MEASURE": ["x_gap"], "POSITION": ["d1", "p"],
        "PLAN": ["R", "o_I", "q"], "ARC1": ["R", "o_I", "q"], "ARC2": ["R", "o_I", "q"],
        "CENTRE": [], "PARKED": [],
    }


def test_live_registers_of_paper() -> None:
    """``paper``: ARC2 steers by ``R`` and the ``arcs-feasible`` invariant reads it; the
    exit of ARC1 reads ``p``, ``R`` and ``phi0``."""
    live = _live("paper")
    assert live["ARC1"] == ["R", "p", "phi0"]
    assert live["ARC2"] == ["R"]
    assert live["CENTRE"] == live["PARKED"] == live["SEARCH"] == []


def _lanes(**cols: Any) -> _Lanes:
    n = len(cols["x_lo"])
    base: dict[str, Any] = {"cell": np.zeros(n, dtype=np.intp), "ph": np.zeros(n, dtype=np.intp),
                            "st": np.zeros(n, dtype=np.intp)}
    for k in ("y", "phi", "s"):
        base.setdefault(k + "_lo", np.zeros(n))
        base.setdefault(k + "_hi", np.zeros(n))
    base.update({k: np.asarray(v) for k, v in cols.items()})
    return _Lanes(base)


def test_slices_along_x_join_again() -> None:
    """Three touching slices of one lane (equal y, heading, odometer): one lane, their
    union."""
    lanes = _lanes(x_lo=np.array([0.0, 1.0, 2.0]), x_hi=np.array([1.0, 2.0, 3.0]))
    out = lanes.merge()
    assert len(out) == 1
    assert (out.cols["x_lo"][0], out.cols["x_hi"][0]) == (0.0, 3.0)


def test_lanes_with_different_poses_stay_apart() -> None:
    """Lanes that entered a state at different ticks differ in heading (or leave a gap
    in x): the hull would lose the correlation of x, y and heading, so they stay."""
    by_heading = _lanes(x_lo=np.array([0.0, 1.0]), x_hi=np.array([1.0, 2.0]),
                        phi_lo=np.array([0.0, 0.01]), phi_hi=np.array([0.0, 0.01]))
    assert len(by_heading.merge()) == 2
    by_gap = _lanes(x_lo=np.array([0.0, 5.0]), x_hi=np.array([1.0, 6.0]))
    assert len(by_gap.merge()) == 2


def test_dead_registers_do_not_keep_lanes_apart() -> None:
    """Registers ``a`` (live) and ``b`` (dead in the state): lanes that differ in ``b``
    only join (its hull kept); lanes that differ in ``a`` stay apart."""
    live = np.array([[True, False]])
    common = {"x_lo": np.array([0.0, 0.0]), "x_hi": np.array([1.0, 1.0])}
    dead_differs = _lanes(**common, r_a_lo=np.array([1.0, 1.0]), r_a_hi=np.array([1.0, 1.0]),
                          r_b_lo=np.array([1.0, 2.0]), r_b_hi=np.array([1.0, 2.0]))
    out = dead_differs.merge(0, live, ["a", "b"])
    assert len(out) == 1
    assert (out.cols["r_b_lo"][0], out.cols["r_b_hi"][0]) == (1.0, 2.0)
    live_differs = _lanes(**common, r_a_lo=np.array([1.0, 2.0]), r_a_hi=np.array([1.0, 2.0]),
                          r_b_lo=np.array([1.0, 1.0]), r_b_hi=np.array([1.0, 1.0]))
    assert len(live_differs.merge(0, live, ["a", "b"])) == 2
    # without liveness every register keeps lanes apart
    assert len(dead_differs.merge()) == 2


def test_the_cap_joins_into_hulls_that_hold_every_lane() -> None:
    """20 lanes of distinct headings, capped at 4: 4 lanes whose hulls cover all 20."""
    rng = np.random.default_rng(0)
    phi = np.sort(rng.uniform(-0.1, 0.1, 20))
    x = rng.uniform(0, 100, 20)
    lanes = _lanes(x_lo=x, x_hi=x + 1.0, phi_lo=phi, phi_hi=phi + 1e-4)
    out = lanes.merge(4)
    assert len(out) == 4
    for i in range(20):
        inside = ((out.cols["x_lo"] <= x[i]) & (out.cols["x_hi"] >= x[i] + 1.0)
                  & (out.cols["phi_lo"] <= phi[i]) & (out.cols["phi_hi"] >= phi[i] + 1e-4))
        assert inside.any(), i
    # adjacent headings are joined first: the hulls do not overlap in heading
    lo, hi = np.sort(out.cols["phi_lo"]), np.sort(out.cols["phi_hi"])
    assert (lo[1:] > hi[:-1]).all()


@pytest.mark.parametrize(("table", "d", "p"), [("paper-full-lock", 60.0, 930.0),
                                               ("corrected", 60.0, 860.0)])
def test_deep_parking_cells_clear_the_kerb(table: str, d: float, p: float) -> None:
    """Cells where the car parks deep in the gap: joining the lanes that leave ARC2 at
    different ticks (full lock), or capping the lanes of the planned radii at 12
    (corrected), let the pose boxes reach the kerb and left these cells unknown. With
    the pose-aware join they are decided: no contact, every run parks."""
    spec = CertifySpec(table, (d, d + 1.25), (p, p + 1.25), cell=1.25, min_cell=1.25)
    (row,) = analyse_chunk(spec, [(d, d + 1.25, p, p + 1.25)])
    verdict, reason, _ = classify(row, load(table))
    assert not row["collide"], reason
    assert verdict in ("parks", "parks-short"), reason



def test_pose_cap_per_register_set_and_group_cap() -> None:
    """Two register sets of 10 pose-distinct lanes each: ``per_pose=3`` leaves 3 per set
    (6 in all), each the hull of lanes of one set; ``per_group=4`` then joins adjacent
    ones into 4, still within a set here, and the hulls cover every y."""
    n = 20
    a = np.repeat([1.0, 2.0], 10)
    y = np.tile(np.arange(10.0), 2)
    lanes = _lanes(x_lo=np.zeros(n), x_hi=np.ones(n), y_lo=y, y_hi=y,
                   r_a_lo=a, r_a_hi=a)
    live = np.array([[True]])
    by_pose = lanes.merge(0, live, ["a"], per_pose=3)
    assert len(by_pose) == 6
    assert (by_pose.cols["r_a_lo"] == by_pose.cols["r_a_hi"]).all()
    both = lanes.merge(4, live, ["a"], per_pose=3)
    assert len(both) == 4
    # 6 segments into 4 buckets of adjacent ones: none crosses the register sets here
    assert (both.cols["r_a_lo"] == both.cols["r_a_hi"]).all()
    assert both.cols["y_lo"].min() == 0.0 and both.cols["y_hi"].max() == 9.0


def test_only_groups_with_a_new_lane_are_joined() -> None:
    """Lanes carry a ``dirty`` flag (added to their group since the last join): a group
    with none is left as it is, a group with one is joined as a whole, and every
    lane comes out clean."""
    n = 8
    cell = np.repeat([0, 1], 4)
    x = np.tile([0.0, 1.0, 2.0, 3.0], 2)
    lanes = _lanes(x_lo=x, x_hi=x + 1.0, cell=cell)
    lanes.cols["dirty"] = np.zeros(n, dtype=bool)
    assert lanes.merge() is lanes  # nothing new anywhere: no work at all
    lanes.cols["dirty"] = np.zeros(n, dtype=bool)
    lanes.cols["dirty"][5] = True  # a lane new in cell 1 only
    out = lanes.merge()
    assert not out.cols["dirty"].any()
    c = out.cols["cell"]
    assert (c == 0).sum() == 4  # cell 0 untouched: its touching boxes stay apart
    assert (c == 1).sum() == 1  # cell 1 joined into one hull
    assert out.cols["x_lo"][c == 1][0] == 0.0 and out.cols["x_hi"][c == 1][0] == 4.0
    # without the flag (tests, callers that do not track it) every group is joined
    del lanes.cols["dirty"]
    assert len(lanes.merge()) == 2


class _Recording(_Reach):
    """The reach, keeping the lanes after every controller tick (for containment)."""

    def __init__(self, *a: Any, **k: Any) -> None:
        super().__init__(*a, **k)
        self.after: list[dict[str, Any]] = []

    def tick(self, lanes: _Lanes, k: int) -> tuple[_Lanes, Interval, Interval]:
        out, speed, steer = super().tick(lanes, k)
        c = out.cols
        self.after.append({k: c[k].copy() for k in ("cell", "st", "x_lo", "x_hi", "y_lo",
                                                   "y_hi", "phi_lo", "phi_hi")})
        return out, speed, steer


def _contained(table: str, boxes: list[tuple[float, float, float, float]], cfg: ReachConfig,
               runs: int, faults: list[tuple[str, ...]]) -> int:
    """Reference runs in ``boxes`` (cycling through them, random d, p, start, the scan
    phases in turn, the fault specs in turn) tick by tick against the reach's lanes
    of their cell; returns the number of ticks checked."""
    t = load(table)
    comp = _Compiled(t)
    b = np.asarray(boxes)
    start = (239.0, 241.0)
    n = len(boxes)
    rec = _Recording(comp, Interval.of(b[:, 0], b[:, 1]), Interval.of(b[:, 2], b[:, 3]),
                     Interval.of(np.full(n, start[0]), np.full(n, start[1])), cfg)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        facts = rec.run()
    assert not facts.may_collide.any() and not facts.may_error.any()
    rng = np.random.default_rng(11)
    checked = 0
    for k in range(runs):
        cell = k % n
        d0, d1, p0, p1 = boxes[cell]
        sc = Scenario(float(rng.uniform(d0, d1)), float(rng.uniform(p0, p1)),
                      world={"start_offset": float(rng.uniform(*start))},
                      scan_phase=phase_seconds(k % 6, 0.02), faults=faults[k % len(faults)])
        tr = simulate(t, sc, record=True).trace
        assert tr is not None
        for i in range(min(len(tr), len(rec.after))):
            lanes = rec.after[i]
            st = comp.code[tr.state[i]]
            ok = ((lanes["cell"] == cell) & (lanes["st"] == st)
                  & (lanes["x_lo"] <= tr.x[i]) & (tr.x[i] <= lanes["x_hi"])
                  & (lanes["y_lo"] <= tr.y[i]) & (tr.y[i] <= lanes["y_hi"])
                  & (lanes["phi_lo"] <= tr.phi[i]) & (tr.phi[i] <= lanes["phi_hi"]))
            assert ok.any(), (k, sc, i, tr.state[i], tr.x[i], tr.y[i], tr.phi[i])
            checked += 1
    return checked


@pytest.mark.parametrize("table", ["paper", "corrected"])
def test_every_reference_tick_lies_in_a_lane(table: str) -> None:
    """The reach's invariant, checked tick by tick: every step of a reference run
    (random d, p, start and scan phase in the cell) has its controller state and pose
    inside a lane of its cell with that state. Two cells per table, one that parks and
    one that refuses; this exercises the late (pending) readings, the pose-aware joins
    and the caps, which the final verdict alone could hide."""
    boxes = [(60.0, 61.25, 905.0, 906.25), (60.0, 61.25, 760.0, 761.25)]
    assert _contained(table, boxes, ReachConfig(), 12, [()]) > 12 * 1000


def test_every_tick_lies_in_a_lane_under_bounded_errors() -> None:
    """The same under laser errors of 1 mm and compass errors of 0.05 deg, the runs
    with constant biases at the bounds (every beam +-1 mm, the compass +-0.05 deg)."""
    c = math.radians(0.05)
    cfg = ReachConfig(laser_abs=1.0, compass=c)
    faults = [("S*:bias=1", f"heading:bias={c!r}"), ("S*:bias=-1", f"heading:bias={-c!r}"),
              (), ("S*:bias=1", f"heading:bias={-c!r}")]
    assert _contained("paper", [(60.0, 61.25, 905.0, 906.25)], cfg, 4, faults) > 4 * 1000


def _one_cell(table: Any) -> tuple[_Compiled, _Reach]:
    """The reach of one noise-free cell: d in [60, 61] mm, p in [900, 901] mm, the
    start at 240 mm."""
    comp = _Compiled(table)
    r = _Reach(comp, Interval.of(np.array([60.0]), np.array([61.0])),
               Interval.of(np.array([900.0]), np.array([901.0])),
               Interval.of(np.array([240.0]), np.array([240.0])), ReachConfig())
    return comp, r


def test_commands_are_intervals_over_the_registers() -> None:
    """ARC1 steers by ``-atan(l / R)``: over R in [700, 800] mm the steering command is
    the interval between the two ends (a regression: the lower bound was overwritten
    by the upper one, so every lane steered by one value)."""
    t = load("corrected")
    comp, r = _one_cell(t)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lanes = r.initial()
    lanes.cols["st"][:] = comp.code["ARC1"]
    lanes.set_iv("r_R", Interval.of(np.full(len(lanes), 700.0), np.full(len(lanes), 800.0)))
    speed, steer = r.outputs(lanes)
    l_ = t.constants["l"]
    assert (steer.lo <= -np.arctan(l_ / 700.0)).all() and (-np.arctan(l_ / 700.0) < steer.hi).all()
    assert (steer.lo < -np.arctan(l_ / 800.0)).all() and (-np.arctan(l_ / 800.0) <= steer.hi).all()
    assert (speed.lo == -t.constants["v_slow"]).all() and (speed.hi == speed.lo).all()


def test_a_beam_read_by_an_invariant_only_is_read() -> None:
    """An invariant may read a beam that no guard, assignment or output reads: the
    reach must still enclose it (it was missing from the environment)."""
    from pathlib import Path

    from baliza.rules import bundled_tables, load_text

    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    assert "\ninvariants:\n" in text
    text = text.replace("\ninvariants:\n", "\ninvariants:\n  - id: sf2-seen\n"
                        "    always: SF2 >= 0\n    in: [ARC1]\n", 1)
    comp = _Compiled(load_text(text, "inv-beam.yaml"))
    assert "SF2" in comp.beams
    assert comp.use[comp.code["ARC1"], comp.beams.index("SF2")]
    assert not comp.use[comp.code["SEARCH"], comp.beams.index("SF2")]


def test_a_tick_whose_firing_lanes_all_vanish_ends_the_lanes() -> None:
    """Every lane fires and the firing part loses every lane (as when no value of a
    latched reading satisfies the guard): the tick returns no lanes instead of
    failing on an empty join."""
    comp, r = _one_cell(load("paper"))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lanes = r.initial()
        # PLAN fires S3.go (R >= R_min) at once on a radius well above R_min
        lanes.cols["st"][:] = comp.code["PLAN"]
        lanes.set_iv("r_R", Interval.of(np.full(len(lanes), 5000.0), np.full(len(lanes), 5000.0)))
        r.fire = lambda lanes, *a: lanes.take(np.zeros(0, dtype=np.intp))  # type: ignore[method-assign]
        out, speed, steer = r.tick(lanes, 0)
    assert len(out) == 0 and speed.lo.size == 0 and steer.lo.size == 0
