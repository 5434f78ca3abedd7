"""Collision, clearance, grazing contact and the no-tunnelling guarantee."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from baliza.sim import (
    CollisionChecker,
    Obstacle,
    Pose,
    VehicleParams,
    World,
    step_arc,
    swept_polygon,
)
from baliza.sim.collision import (
    clearance_matrix,
    footprint_polygons,
    intersects_matrix,
    step_reach_np,
    swept_polygons_np,
)


def _world(*obs: tuple[str, shapely.Polygon]) -> World:
    return World(tuple(Obstacle(n, p) for n, p in obs), Pose(0, 0, 0))


def test_clearance_hand_values(veh: VehicleParams) -> None:
    # body y in [-130, 130], x in [-65, 415]
    w = _world(("right", shapely.box(0, -300, 100, -200)),
               ("ahead", shapely.box(500, -10, 510, 10)),
               ("corner", shapely.box(418, 134, 430, 140)))
    cc = CollisionChecker(w, veh)
    assert cc.clearance(Pose(0, 0, 0)) == pytest.approx([70.0, 85.0, 5.0])  # corner: 3-4-5
    cc.observe(Pose(0, 0, 0))
    cc.observe(Pose(0, -60, 0))
    assert cc.min_clearance == pytest.approx([10.0, 85.0, 5.0])


def test_grazing_contact_counts_and_near_miss_does_not(veh: VehicleParams) -> None:
    touching = _world(("wall", shapely.box(-500, -200, 1500, -130)))  # edge on the right side
    near = _world(("wall", shapely.box(-500, -200, 1500, -130.001)))
    p0, p1 = Pose(0, 0, 0), Pose(200, 0, 0)
    assert CollisionChecker(touching, veh).hits(p0, p1) == [0]
    assert CollisionChecker(near, veh).hits(p0, p1) == []
    assert CollisionChecker(near, veh).clearance(p1)[0] == pytest.approx(0.001, abs=1e-9)


def test_no_tunnelling_through_thin_wall(veh: VehicleParams) -> None:
    wall = shapely.box(1000, -500, 1001, 500)  # 1 mm thick
    w = _world(("wall", wall))
    cc = CollisionChecker(w, veh)
    p0 = Pose(0, 0, 0)
    p1 = step_arc(p0, 2500.0, 0.0, 1.0, VehicleParams(v_max=1e5))  # jumps 2.5 m in one step
    # neither end pose touches the wall: a per-pose check would miss it
    assert not veh.footprint(p0).intersects(wall)
    assert not veh.footprint(p1).intersects(wall)
    assert cc.hits(p0, p1) == [0]
    contact = cc.check_step(lambda tau: step_arc(p0, 2500.0, 0.0, tau, VehicleParams(v_max=1e5)),
                            1.0)
    assert contact is not None and contact.obstacle == "wall"
    assert contact.t == pytest.approx((1000 - 415) / 2500, abs=1e-6)
    assert contact.point[0] == pytest.approx(1000.0, abs=1e-3)


def test_no_tunnelling_past_a_thin_post_while_turning() -> None:
    veh = VehicleParams(v_max=1e5)
    p0 = Pose(0, 0, 0)
    # a quarter turn at full lock in one step; a 0.5 mm post on the arc of the front-left corner
    p1 = step_arc(p0, math.pi / 2 * veh.R_min, veh.theta_max, 1.0, veh)
    mid = step_arc(p0, math.pi / 4 * veh.R_min, veh.theta_max, 1.0, veh)
    fr = veh.corners(mid)[1]  # front-right corner: the outermost arc of a left turn
    post = shapely.Point(*fr).buffer(0.5)
    assert not veh.footprint(p0).intersects(post)
    assert not veh.footprint(p1).intersects(post)
    cc = CollisionChecker(_world(("post", post)), veh)
    assert cc.hits(p0, p1) == [0]
    contact = cc.check_step(lambda tau: step_arc(p0, math.pi / 2 * veh.R_min, veh.theta_max,
                                                 tau, veh), 1.0)
    assert contact is not None
    assert contact.t == pytest.approx(0.5, abs=0.01)
    # the same post moved 1 mm outwards is not touched, though the coarse hull meets it
    out = shapely.Point(*(fr + 1.0 * (fr - (0.0, veh.R_min)) / np.hypot(*(fr - (0.0, veh.R_min)))))
    cc2 = CollisionChecker(_world(("post", out.buffer(0.5))), veh)
    assert cc2.check_step(lambda tau: step_arc(p0, math.pi / 2 * veh.R_min, veh.theta_max,
                                               tau, veh), 1.0) is None


def test_coarse_hull_false_positive_is_rejected_by_check_step(veh: VehicleParams) -> None:
    # reversing at full lock: the hull of two consecutive footprints bulges ~2 mm past the
    # real swept area at the rotating sides (dt = 0.2 s); an obstacle 0.3 mm away must not count
    p0 = Pose(0, 0, 0)
    v, th, dt = -100.0, -veh.theta_max, 0.2

    def at(tau: float) -> Pose:
        return step_arc(p0, v, th, tau, veh)

    samples = [veh.footprint(at(t)) for t in np.linspace(0, dt, 400)]
    union = shapely.union_all(samples)
    hull = swept_polygon(p0, at(dt), veh)
    extra = hull.difference(union.buffer(0.3))
    assert not extra.is_empty  # the coarse hull over-reports here
    probe = extra.representative_point().buffer(0.01)
    cc = CollisionChecker(_world(("probe", probe)), veh)
    assert cc.hits(p0, at(dt)) == [0]
    assert cc.check_step(at, dt) is None


@pytest.mark.parametrize("steer", [-0.52, -0.2, 0.1, 0.52])
@pytest.mark.parametrize("speed", [-400.0, 300.0])
def test_swept_polygon_covers_the_motion(steer: float, speed: float) -> None:
    veh = VehicleParams()
    p0 = Pose(10, -20, 0.3)
    dt = 0.9  # large step: heading changes up to ~35 deg, exercises sub-steps
    p1 = step_arc(p0, speed, steer, dt, veh)
    swept = swept_polygon(p0, p1, veh).buffer(1e-6)
    for tau in np.linspace(0, dt, 60):
        assert swept.covers(veh.footprint(step_arc(p0, speed, steer, float(tau), veh)))


def test_swept_margin_is_bounded_by_corner_displacement() -> None:
    veh = VehicleParams()
    p0 = Pose(0, 0, 0)
    p1 = step_arc(p0, -50.0, -veh.theta_max, 0.02, veh)
    swept = swept_polygon(p0, p1, veh)
    exact_union = shapely.union_all(
        [veh.footprint(step_arc(p0, -50.0, -veh.theta_max, t, veh))
         for t in np.linspace(0, 0.02, 50)]
    )
    c_max = float(np.max(np.hypot(*(veh.corners(p1) - veh.corners(p0)).T)))
    assert swept.covers(exact_union.buffer(-1e-6))
    assert swept.hausdorff_distance(exact_union) <= c_max + 1e-6


def test_start_inside_obstacle_is_already_touching(veh: VehicleParams) -> None:
    w = _world(("box", shapely.box(0, 0, 10, 10)))
    assert CollisionChecker(w, veh).clearance(Pose(0, 0, 0))[0] == 0.0


def test_batch_helpers(veh: VehicleParams) -> None:
    obstacles = np.array([shapely.box(0, -300, 100, -200), shapely.box(1000, -500, 1001, 500)])
    x = np.array([0.0, 0.0, 600.0])
    y = np.array([0.0, -100.0, 0.0])
    phi = np.zeros(3)
    fps = footprint_polygons(x, y, phi, veh)
    assert intersects_matrix(fps, obstacles).tolist() == [[False, False], [True, False],
                                                          [False, True]]
    assert clearance_matrix(fps, obstacles)[0] == pytest.approx([70.0, 585.0])
    swept = swept_polygons_np(x, y, phi, x + 2000, y, phi, veh)
    assert intersects_matrix(swept, obstacles)[:, 1].tolist() == [True, True, True]
    turn = swept_polygons_np([0.0], [0.0], [0.0], [50.0], [5.0], [0.2], veh)
    assert turn[0].covers(veh.footprint(Pose(50, 5, 0.2)))


def test_step_reach_bounds_the_swept_hull(veh: VehicleParams) -> None:
    rng = np.random.default_rng(11)
    x0, y0 = rng.uniform(-100, 100, (2, 30))
    phi0 = rng.uniform(-1, 1, 30)
    v = rng.uniform(-300, 300, 30)
    th = rng.uniform(-0.5, 0.5, 30)
    from baliza.sim import step_arc_np

    x1, y1, phi1 = step_arc_np(x0, y0, phi0, v, th, 0.1, veh.l)
    reach = step_reach_np(x0, y0, phi0, x1, y1, phi1, veh)
    swept = swept_polygons_np(x0, y0, phi0, x1, y1, phi1, veh)
    start = footprint_polygons(x0, y0, phi0, veh)
    for i in range(30):
        assert swept[i].hausdorff_distance(start[i]) <= reach[i] + 1e-9
