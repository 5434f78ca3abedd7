"""What the certificate's reach keeps of a guard decided on held laser readings.

Two mechanisms (:mod:`verify.certify.reach`):

* a guard that reads held readings, registers and constants only, once failed on a
  lane, stays failed until the next scan (the lane's ``q_<id>`` flag), even after a
  join whose hull of the narrowed readings would let it hold again;
* at the tick after a scan, the x box of a lane on which the guard of a transition
  into a final state is undecided is narrowed, for each outcome, to the slices on
  which that outcome is possible (:meth:`_Reach.contract`).

Both are checked for soundness on concrete poses and on reference runs, and for
effect on the ``centred`` criterion of ``corrected`` in a 2.5 mm cell, which the
reach left unproved before (a centring error of up to 33 mm against 24 mm).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from baliza.rules import load
from baliza.rules.interval import Bool3, Interval
from baliza.verify.certify.cells import CertifySpec, analyse_chunk, classify, phase_seconds
from baliza.verify.certify.reach import ReachConfig, _Compiled, _Lanes, _Reach, reach
from baliza.verify.closedloop.world import Scenario, simulate

#: a 2.5 mm cell of ``corrected`` where lanes that entered CENTRE at different ticks
#: are joined (the cap), so their held readings are hulled
WIDE = (39.0, 41.5, 833.4389956114474, 835.9389956114474)


def test_held_guards_of_corrected() -> None:
    """Hand-derived from the table: the guards that read a beam and otherwise only
    registers and constants (the gap's end, ``S1.gap-short`` / ``S1.gap-found``, and the
    arcs' ends also read the odometer, which changes every tick)."""
    assert set(_Compiled(load("corrected")).held) == {
        "S1.gap-start", "S2.stop", "S4.too-close", "S5.centred"}


def _centre_lanes(width: float) -> tuple[_Reach, _Lanes, Any, list[str]]:
    """Phase-0 lanes of ``corrected`` (d 60..61, p 900..901) in CENTRE just after a
    scan, their x box ``width`` [mm] wide around the centred pose, with the guard of
    ``S5.centred``."""
    t = load("corrected")
    comp = _Compiled(t)
    r = _Reach(comp, Interval.of(np.array([60.0]), np.array([61.0])),
               Interval.of(np.array([900.0]), np.array([901.0])),
               Interval.of(np.array([240.0]), np.array([240.0])), ReachConfig())
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lanes = r.initial()
    lanes = lanes.take(np.flatnonzero(lanes.cols["ph"] == 0)[:1])
    v = r.veh
    front, rear = r.obst["front_car"], r.obst["rear_car"]
    # heading 0: gap_front == gap_rear where x = (front.x0 + rear.x1 - (L - b) + b) / 2
    xc = 0.5 * (front.x0.lo[0] + rear.x1.lo[0] - (v.L - v.b) + v.b)
    yc = -(v.W + 60.5)
    lanes.cols["st"][:] = comp.code["CENTRE"]
    for q, lo, hi in (("x", xc - width / 2, xc + width / 2), ("y", yc - 0.5, yc + 0.5),
                      ("phi", -1e-3, 1e-3)):
        lanes.set_iv(q, Interval.of(np.array([lo]), np.array([hi])))
        lanes.set_iv("sc_" + q, lanes.iv(q))
    for b in comp.beams:
        lanes.cols["b_" + b + "_pend"][:] = True
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lanes = r.read(lanes)
    for tr, guard, _a, beams, _t in comp.trans[comp.code["CENTRE"]]:
        if tr.id == "S5.centred":
            return r, lanes, guard, beams
    raise AssertionError("no S5.centred")


def _point(r: _Reach, lanes: _Lanes, x: float) -> _Lanes:
    """The lane at one x (its y and heading box kept), read again."""
    one = lanes.take(np.zeros(1, dtype=np.intp))
    one.set_iv("x", Interval.of(np.array([x]), np.array([x])))
    one.set_iv("sc_x", one.iv("x"))
    for b in r.comp.beams:
        one.cols["b_" + b + "_pend"][:] = True
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return r.read(one)


@pytest.mark.parametrize("want", [True, False])
def test_contraction_keeps_every_pose_of_its_outcome(want: bool) -> None:
    """Every x of the box at which the guard certainly takes the outcome (its readings
    enclosed at that one x) lies in the narrowed box, and the box is narrowed: of a
    40 mm box around the centre, firing keeps the part from about 5 mm behind the
    centre (SF3 - SR3 <= 10 mm) and "not yet" the part behind it."""
    r, lanes, guard, beams = _centre_lanes(40.0)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        g, _ = guard(r.env(lanes))
        assert isinstance(g, Bool3) and bool(g.maybe[0])
        out = r.contract(lanes.take(np.zeros(1, dtype=np.intp)), np.ones(1, dtype=bool),
                         guard, beams, want)
    assert len(out) == 1
    lo, hi = float(out.cols["x_lo"][0]), float(out.cols["x_hi"][0])
    assert lo >= lanes.cols["x_lo"][0] and hi <= lanes.cols["x_hi"][0]
    x0, x1 = float(lanes.cols["x_lo"][0]), float(lanes.cols["x_hi"][0])
    assert hi - lo < 30.5  # slices of 5 mm: the one that straddles the edge is kept
    if want:
        assert hi == x1 and lo > x0 + 5.0
    else:
        assert lo == x0 and hi < x1 - 10.0
    assert out.cols["sc_x_lo"][0] == lo and out.cols["sc_x_hi"][0] == hi
    decided = 0
    for x in np.linspace(lanes.cols["x_lo"][0], lanes.cols["x_hi"][0], 161):
        one = _point(r, lanes, float(x))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            g1, _ = guard(r.env(one))
        assert isinstance(g1, Bool3)
        sure = g1.true if want else g1.false
        if bool(np.all(sure)):
            decided += 1
            assert lo <= x <= hi
            for b in beams:  # the readings kept hold the point's readings
                assert (out.cols["b_" + b + "_lo"][0] <= one.cols["b_" + b + "_lo"]).all()
                assert (one.cols["b_" + b + "_hi"] <= out.cols["b_" + b + "_hi"][0]).all()
    assert decided > 40


def test_contraction_leaves_other_lanes_and_drops_impossible_ones() -> None:
    """Lanes not asked for are returned unchanged; a lane whose every slice is certainly
    centred has no "not yet" part and is dropped from the stay branch."""
    r, lanes, guard, beams = _centre_lanes(40.0)
    two = lanes.take(np.zeros(2, dtype=np.intp))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        out = r.contract(two, np.array([False, True]), guard, beams, True)
    assert len(out) == 2
    assert sorted(out.cols["x_hi"] - out.cols["x_lo"])[1] == pytest.approx(40.0)
    # a box well past the centre (SF3 - SR3 far below 2 centre_tol everywhere)
    past = lanes.take(np.zeros(1, dtype=np.intp))
    for q in ("x", "sc_x"):
        past.cols[q + "_lo"] = past.cols[q + "_lo"] + 60.0
        past.cols[q + "_hi"] = past.cols[q + "_hi"] + 60.0
    for b in r.comp.beams:
        past.cols["b_" + b + "_pend"][:] = True
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        past = r.read(past)
        g, _ = guard(r.env(past))
        assert isinstance(g, Bool3) and bool(g.true.all())
        # asked as if undecided: no slice may fail the guard, nothing stays
        assert len(r.contract(past, np.ones(len(past), dtype=bool), guard, beams, False)) == 0


def test_wide_cell_of_corrected_is_proved_centred() -> None:
    """The 2.5 mm cell where the reach bounded the centring error by [-6.2, 33.5] mm
    (hulled readings of joined lanes fired long after the centre) now proves every
    criterion, and its bound holds the centring error of reference runs at each scan
    phase."""
    spec = CertifySpec("corrected", (WIDE[0], WIDE[1]), (WIDE[2], WIDE[3]), cell=2.5,
                       min_cell=2.5)
    t = load("corrected")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        rows = analyse_chunk(spec, [WIDE])
    verdict, reason, _ = classify(rows[0], t)
    assert verdict == "parks", reason
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        f = reach(t, Interval.of(np.array([WIDE[0]]), np.array([WIDE[1]])),
                  Interval.of(np.array([WIDE[2]]), np.array([WIDE[3]])),
                  Interval.of(np.array([239.0]), np.array([241.0])), ReachConfig())
    lo, hi = f.metric_lo["centring_error"][0], f.metric_hi["centring_error"][0]
    assert -8.0 < lo and hi < 12.0
    rng = np.random.default_rng(5)
    for m in range(6):
        sc = Scenario(float(rng.uniform(WIDE[0], WIDE[1])), float(rng.uniform(WIDE[2], WIDE[3])),
                      world={"start_offset": float(rng.uniform(239.0, 241.0))},
                      scan_phase=phase_seconds(m, 0.02))
        out = simulate(t, sc, record=False)
        assert out.kind == "parked"
        assert lo <= out.metrics.centring_error <= hi


def test_a_reading_outside_its_declared_range_is_no_reading() -> None:
    """An edited table declares SF1 within [20, 400] mm: the engine takes a reading
    beyond it as no reading, so the gap (SF1 about 500 mm into it) is never seen and
    the car drives on and refuses. The certificate must follow that (it took the
    reading as a value and had the car park)."""
    from pathlib import Path

    from baliza.rules import bundled_tables, load_text

    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    old = 'SF1: {range: [20, 4000], unit: mm'
    assert old in text
    t = load_text(text.replace(old, 'SF1: {range: [20, 400], unit: mm', 1), "narrow-sf1.yaml")
    cell = (60.0, 61.25, 905.0, 906.25)
    out = simulate(t, Scenario(60.5, 905.5, world={"start_offset": 240.0}), record=False)
    assert out.kind == "refused"
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        f = reach(t, Interval.of(np.array([cell[0]]), np.array([cell[1]])),
                  Interval.of(np.array([cell[2]]), np.array([cell[3]])),
                  Interval.of(np.array([239.0]), np.array([241.0])), ReachConfig())
    assert bool(f.may_refused[0]) and not bool(f.may_parked[0])
    assert not bool(f.may_collide[0]) and not bool(f.may_error[0])


def test_an_odometer_that_may_leave_its_declared_range_is_not_followed() -> None:
    """The odometer declared within [-1000000, 500] mm: past 500 mm the engine has no
    odometer reading (the gap's measure is then never taken). The reach does not
    follow that case: the cell is marked as possibly erring, with a note, never
    decided."""
    from pathlib import Path

    from baliza.rules import bundled_tables, load_text

    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    old = "    range: [-1000000, 1000000]\n    unit: mm\n    max_step: 50"
    assert old in text
    t = load_text(text.replace(old, old.replace("1000000]", "500]"), 1), "short-odo.yaml")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        f = reach(t, Interval.of(np.array([60.0]), np.array([61.25])),
                  Interval.of(np.array([905.0]), np.array([906.25])),
                  Interval.of(np.array([239.0]), np.array([241.0])), ReachConfig())
    assert bool(f.may_error[0])
    assert any("odometer may leave its declared range" in n for n in f.notes)
