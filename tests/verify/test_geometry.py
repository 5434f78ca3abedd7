"""Geometry obligations of Eq. 1 / Eq. 5 (verify.geometry): values, proofs, refutations."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import shapely
import z3

from baliza.rules import load, load_text
from baliza.rules.model import Table
from baliza.verify.geometry import (
    PAPER_MARGIN,
    GeometryConfig,
    feasibility_boundary,
    geometry_results,
    maneuver_at,
    plane,
)
from baliza.verify.results import Result, Verdict

PAPER_TEXT = (Path(__file__).resolve().parents[2] / "rules" / "tables" / "paper.yaml").read_text()
GUARD = "when: R >= R_min\n"
TEST_RLIMIT = 1_000_000  # deterministic per-query budget of the variants (z3 units)
FAST = GeometryConfig(boundary_d=(0.25,))
PAPER = GeometryConfig(boundary_d=(0.15, 0.25, 0.40))
W, L, B = 260.0, 480.0, 65.0


def _variant(tmp_path: Path, name: str, old: str, new: str) -> Table:
    assert PAPER_TEXT.count(old) >= 1, old
    path = tmp_path / f"{name}.yaml"
    path.write_text(PAPER_TEXT.replace(old, new, 1))
    return load(path)


@cache
def _paper_results() -> dict[str, Result]:
    return {r.id: r for r in geometry_results(load("paper"), replay=False, config=PAPER)}


def _by_id(results: list[Result]) -> dict[str, Result]:
    return {r.id: r for r in results}


# ----------------------------------------------------------------------------- values


def test_hand_computed_eq5_values() -> None:
    m = maneuver_at(load("paper"), 65.0, 800.0)
    assert m["R"] == pytest.approx((325**2 + 800**2) / (4 * 325))
    assert m["R"] == pytest.approx(573.56, abs=0.01)
    assert m["R_eq5"] == pytest.approx(m["R"])
    assert m["p_min"] == pytest.approx(688.44, abs=0.01)
    assert m["R_min"] == pytest.approx(580.24, abs=0.01)
    assert m["admitted"] is False  # 573.56 < 580.24: refused
    assert m["steer1_deg"] == pytest.approx(-math.degrees(math.atan(335 / m["R"])))
    assert m["r1"] == pytest.approx(m["R"]) and m["r2"] == pytest.approx(m["R"])
    # tangent heading at M: sin(gamma) = p / (2R); the exit guard fires there
    assert math.sin(math.radians(m["gamma_deg"])) == pytest.approx(800 / (2 * m["R"]))
    assert m["switch_deg"] == pytest.approx(m["gamma_deg"], abs=1e-6)


def test_closed_form_margins_by_hand() -> None:
    # d = 0.25 W, p = p_min + 110: worked example of docs/geometry.md
    d, p = 65.0, 688.4389956114474 + 110
    h, w = W + d, W / 2
    m = maneuver_at(load("paper"), d, p)
    R = (h * h + p * p) / (4 * h)
    assert m["R"] == pytest.approx(R)
    mg = m["margins"]
    assert mg["front-car.arc1"] == pytest.approx((R - w) - math.hypot(B, R - w - d))
    assert mg["kerb.arc2"] == pytest.approx(R + w + 50 - math.hypot(R + w, B))
    radial = math.hypot(p - B, R - w) - math.hypot(L - B, R + w)
    assert mg["front-car.arc2"] == pytest.approx(radial)
    assert mg["rear-car.arc2"] == pytest.approx(0.0, abs=1e-9)  # touches at F


@pytest.mark.parametrize("d,p", [(39.0, 688.44), (39.0, 777.6), (65.0, 805.5), (104.0, 700.0)])
def test_sweep_agrees_with_sampled_shapely(d: float, p: float) -> None:
    h = W + d
    R = (h * h + p * p) / (4 * h)
    lay = plane.Layout(W, L, B, d, p, 50.0, -B)
    path = plane.Path(R, R, math.asin(p / (2 * R)))
    cf = plane.closed_form(lay, path)
    for arc in plane.ARCS:
        for ob in plane.OBSTACLES:
            sw = plane.sweep(lay, path, arc, ob)
            obs = lay.polygon(ob)
            areas = [plane.body(*path.pose(arc, a, lay), lay).intersection(obs).area
                     for a in np.linspace(0, path.gamma, 721)]
            assert sw.overlap == (max(areas) > 1.0), (arc, ob)
            m = cf[f"{ob}.arc{arc}"]
            if m.value > 1e-6:
                assert not sw.overlap, (arc, ob)
            elif m.exact and m.value < -1e-6:
                assert sw.overlap, (arc, ob)


def test_hints_are_implied() -> None:
    """The radial hint added to the clearance queries is an identity on the unit circle."""
    r, s, c, u, v, xr, yr = z3.Reals("r s c u v xr yr")
    X, Y = xr + u * c - v * s, yr + u * s + v * c
    for ox, oy, sign, ref in ((0, -r, 1, (-r * s, -r + r * c)), (0, r, -1, (r * s, r - r * c))):
        solver = z3.Solver()
        solver.add(s * s + c * c == 1, xr == ref[0], yr == ref[1])
        solver.add((X - ox) ** 2 + (Y - oy) ** 2 != u * u + (v + sign * r) ** 2)
        assert solver.check() == z3.unsat


# ----------------------------------------------------------------------------- paper table


def test_paper_obligations_proved() -> None:
    res = _paper_results()
    for rid in ("geometry.tangent", "geometry.switch", "geometry.steer-limit",
                "geometry.steer-limit.converse",
                *(f"geometry.clear.{o}.arc{a}" for a in plane.ARCS for o in plane.OBSTACLES)):
        assert res[rid].verdict is Verdict.PROVED, (rid, res[rid].message)
        assert res[rid].location is not None and res[rid].location.line > 0
        assert res[rid].kind.startswith("geometry.")
    loc = res["geometry.steer-limit"].location
    assert loc is not None and loc.line == load("paper").transition("S3.go").guard_loc.line


def test_paper_contact_at_f_reported() -> None:
    r = _paper_results()["geometry.clear.rear-car.at-F"]
    assert r.verdict is Verdict.VIOLATED and r.severity == "warning"
    assert r.witness is not None and r.witness["admitted"]
    stop = r.details["step4_stop"]
    assert stop and all(0 < x["stop_heading_deg"] < 10 for x in stop)


def test_paper_boundary_result() -> None:
    r = _paper_results()["geometry.boundary"]
    assert r.severity == "info"
    rows = {row["d_over_W"]: row for row in r.details["rows"]}
    assert r.details["increasing_in_d"] is True
    for row in rows.values():
        assert row["binding"] in ("start guard", "both")
    mid = rows[0.25]["p_star_minus_p_min"]
    assert mid == pytest.approx(117.0, abs=0.5)
    assert abs(mid - PAPER_MARGIN) < 10  # the paper's "+110 mm" at mid d
    assert r.details["margin_min"] < PAPER_MARGIN < r.details["margin_max"]


def test_boundary_monotone_and_closed_form() -> None:
    t = load("paper")
    ds = np.linspace(0.15 * W, 0.40 * W, 6)
    bd = feasibility_boundary(t, ds)
    assert np.all(np.isfinite(bd.p_star))
    assert np.all(np.diff(bd.p_star) > 0)  # bigger d needs bigger p (Fig. 9)
    assert bool(np.all(bd.monotone))
    R_min = 335 / math.tan(math.radians(30))
    h = W + ds
    # R >= R_min  <=>  p >= sqrt(h (4 R_min - h)) (Eq. 5 solved for p)
    np.testing.assert_allclose(bd.p_star, np.sqrt(h * (4 * R_min - h)), atol=1e-4)
    np.testing.assert_allclose(bd.margin, bd.p_star - bd.p_min)


# ----------------------------------------------------------------------------- variants


def test_guard_09_rmin_refuted(tmp_path: Path) -> None:
    t = _variant(tmp_path, "g09", GUARD, "when: R >= 0.9 * R_min\n")
    res = _by_id(geometry_results(t, replay=False, config=FAST, rlimit=TEST_RLIMIT))
    r = res["geometry.steer-limit"]
    assert r.verdict is Verdict.VIOLATED and r.witness is not None
    w = r.witness
    R_min = 335 / math.tan(math.radians(30))
    assert 0.9 * R_min <= w["R"] < R_min
    assert max(abs(w["steer1_deg"]), abs(w["steer2_deg"])) > 30.0
    # plain-float replay of the witness
    m = maneuver_at(t, w["d"], w["p"])
    assert m["admitted"] and abs(m["steer1_deg"]) > 30.0
    assert res["geometry.steer-limit.converse"].verdict is Verdict.PROVED
    assert res["geometry.tangent"].verdict is Verdict.PROVED


def test_guard_removed_refuted(tmp_path: Path) -> None:
    t = _variant(tmp_path, "true", GUARD, "when: true\n")
    res = _by_id(geometry_results(t, replay=False, config=FAST, rlimit=TEST_RLIMIT))
    assert res["geometry.steer-limit"].verdict is Verdict.VIOLATED
    r = res["geometry.clear.front-car.arc2"]
    assert r.verdict is Verdict.VIOLATED and r.witness is not None
    m = maneuver_at(t, r.witness["d"], r.witness["p"])
    assert m["admitted"] and not m["clear"] and m["margins"]["front-car.arc2"] < 0
    # the clearance alone would let it park much closer to p_min, with the opposite trend in d
    rows = res["geometry.boundary"].details["rows"]
    assert rows[0]["binding"] == "clearance"


def test_arc1_radius_breaks_tangency(tmp_path: Path) -> None:
    t = _variant(tmp_path, "arc08", "steer: -atan(l / R)", "steer: -atan(l / (0.8*R))")
    res = _by_id(geometry_results(t, replay=False, config=FAST, rlimit=TEST_RLIMIT))
    r = res["geometry.tangent"]
    assert r.verdict is Verdict.VIOLATED and r.witness is not None
    w = r.witness
    assert w["r1"] == pytest.approx(0.8 * w["R"])
    h = W + w["d"]
    assert math.hypot(w["p"], w["r1"] + w["r2"] - h) != pytest.approx(w["r1"] + w["r2"])
    assert r.location is not None and r.location.line == t.state("ARC1").output_locs["steer"].line
    assert res["geometry.switch"].verdict is Verdict.VIOLATED


def test_no_maneuver_section() -> None:
    cut, resume = PAPER_TEXT.index("maneuver:"), PAPER_TEXT.index("invariants:")
    text = PAPER_TEXT[:cut] + PAPER_TEXT[resume:]
    res = geometry_results(load_text(text, "nomaneuver.yaml"), replay=False)
    assert len(res) == 1
    assert res[0].verdict is Verdict.UNKNOWN and "maneuver" in res[0].message


# ----------------------------------------------------------------------------- simulator


def test_replay_in_simulator(tmp_path: Path) -> None:
    from baliza.sim import OUTCOME_KINDS

    t = _variant(tmp_path, "g09", GUARD, "when: R >= 0.9 * R_min\n")
    cfg = GeometryConfig(boundary_d=(0.25,), replay_offsets=(-10.0, 10.0))
    res = _by_id(geometry_results(t, replay=True, config=cfg))
    sim = res["geometry.steer-limit"].details["simulated"]
    assert sim["outcome"] in OUTCOME_KINDS
    assert "min_clearance" in sim
    rows = res["geometry.boundary"].details["replay"]
    assert {r["geometry"] for r in rows} == {"refused by the start guard", "clears"}
    for row in rows:
        if row["geometry"].startswith("refused"):
            assert row["simulated"]["outcome"] == "refused"
        else:  # the geometry says the S clears: the simulator must not hit anything
            assert row["simulated"]["outcome"] == "parked"


def test_shapely_polygon_helpers() -> None:
    lay = plane.Layout(W, L, B, 65.0, 800.0, 50.0, -B)
    assert lay.polygon("front-car").equals(shapely.box(-B, -455, L - B, -195))
    assert lay.polygon("rear-car").bounds == (-B - 800 - L, -455.0, -B - 800, -195.0)


# ----------------------------------------------------------------------------- corrected table

CORRECTED_TEXT = (Path(__file__).resolve().parents[2] / "rules" / "tables"
                  / "corrected.yaml").read_text()
R_MIN = 335 / math.tan(math.radians(30))
S_MARGIN = 0.1 * L


def _corrected_variant(tmp_path: Path, name: str, old: str, new: str) -> Table:
    assert CORRECTED_TEXT.count(old) == 1, old
    path = tmp_path / f"{name}.yaml"
    path.write_text(CORRECTED_TEXT.replace(old, new, 1))
    return load(path)


@cache
def _corrected_results() -> dict[str, Result]:
    return {r.id: r for r in geometry_results(load("corrected"), replay=False, config=FAST,
                                               rlimit=TEST_RLIMIT)}


def test_corrected_obligations_proved() -> None:
    res = _corrected_results()
    for rid in ("geometry.tangent", "geometry.switch", "geometry.steer-limit",
                "geometry.steer-limit.converse", "geometry.clear.rear-car.at-F",
                *(f"geometry.clear.{o}.arc{a}" for a in plane.ARCS for o in plane.OBSTACLES)):
        assert res[rid].verdict is Verdict.PROVED, (rid, res[rid].message)
    assert "odometer" in res["geometry.switch"].message
    assert res["geometry.tangent"].details["path"] == ["S1.gap-start", "S1.gap-found", "S2.stop"]
    sample = res["geometry.clear.rear-car.at-F"].details["samples"][0]
    assert sample["gap_mm"] == pytest.approx(S_MARGIN)  # F' leaves s behind the car


def test_corrected_registers_at_i() -> None:
    m = maneuver_at(load("corrected"), 65.0, 850.0)
    h, q = W + 65.0, 850.0 - S_MARGIN
    assert m["q"] == pytest.approx(q)
    assert m["R"] == pytest.approx((h * h + q * q) / (4 * h))  # d = mean of d1 and SR1 - W/2
    assert math.sin(math.radians(m["gamma_deg"])) == pytest.approx(q / (2 * m["R"]))
    assert m["switch_deg"] == pytest.approx(m["gamma_deg"], abs=1e-6)  # odometer exit at M


def _p_star(h: np.ndarray, shift: float = 0.0) -> np.ndarray:
    hh = h + shift
    return S_MARGIN + np.sqrt(hh * (4 * R_MIN - hh))


def test_corrected_boundary_closed_form() -> None:
    ds = np.array([39.0, 65.0, 104.0])
    bd = feasibility_boundary(load("corrected"), ds)
    # R = (h^2 + q^2) / 4h >= R_min with q = p - s  <=>  p >= s + sqrt(h (4 R_min - h))
    np.testing.assert_allclose(bd.p_star, _p_star(W + ds), atol=1e-4)
    assert bd.p_star[0] == pytest.approx(825.5, abs=0.1)
    assert bd.p_star[-1] == pytest.approx(892.0, abs=0.1)
    assert bd.binding == ["start guard"] * 3


def test_corrected_d1_path_assignment_shifts_boundary(tmp_path: Path) -> None:
    t = _corrected_variant(tmp_path, "d1", "d1: SF1 - W / 2}", "d1: SF1 - W / 2 + 20}")
    ds = np.array([39.0, 104.0])
    bd = feasibility_boundary(t, ds)
    # d latched as (d1 + SR1 - W/2) / 2 = d + 10: Eq. 5 sees h + 10
    np.testing.assert_allclose(bd.p_guard, _p_star(W + ds, 10.0), atol=1e-4)
    assert maneuver_at(t, 65.0, 850.0)["R"] == pytest.approx(
        ((W + 75) ** 2 + (850 - S_MARGIN) ** 2) / (4 * (W + 75)))


def test_corrected_without_length_refuted(tmp_path: Path) -> None:
    t = _corrected_variant(tmp_path, "nolen", "  length: q ", "  # length: q ")
    res = _by_id(geometry_results(t, replay=False, config=FAST, rlimit=TEST_RLIMIT))
    r = res["geometry.tangent"]
    assert r.verdict is Verdict.VIOLATED and r.witness is not None, r.message
    assert "not tangent" in r.message and "planned length q" in r.message
    w = r.witness
    h = W + w["d"]
    assert w["q"] == pytest.approx(w["p"])  # the S is taken to end at F = (-p, -h)
    assert w["R"] == pytest.approx((h * h + (w["p"] - S_MARGIN) ** 2) / (4 * h))
