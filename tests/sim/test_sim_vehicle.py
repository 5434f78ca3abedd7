"""Kinematics (Eq. 3/4), actuator limits, footprint geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baliza.sim import (
    Pose,
    VehicleParams,
    limit_command,
    step_arc,
    step_arc_np,
    step_euler,
    step_euler_np,
    wrap_angle,
)
from baliza.sim.vehicle import footprint_corners_np, turning_radius, wrap_angle_np


def test_table2_defaults(veh: VehicleParams) -> None:
    assert (veh.W, veh.L, veh.l, veh.b) == (260, 480, 335, 65)
    assert veh.theta_max == pytest.approx(math.radians(30))
    assert veh.R_min == pytest.approx(580.0, abs=0.5)  # Table 2: 580 mm
    assert veh.front_overhang == pytest.approx(80.0)


def test_footprint_around_rear_axle(veh: VehicleParams) -> None:
    fp = veh.footprint(Pose(0, 0, 0))
    assert fp.bounds == pytest.approx((-65, -130, 415, 130))
    assert fp.area == pytest.approx(260 * 480)
    rot = veh.corners(Pose(10, 20, math.pi / 2))
    # heading +y: body x-axis maps to world +y, rear-right corner (-b, -W/2) -> (10+130, 20-65)
    assert rot[0] == pytest.approx([140, -45])
    assert veh.body_centre(Pose(0, 0, 0)) == pytest.approx((175, 0))


@pytest.mark.parametrize("theta_deg", [5, 17, 30])
def test_constant_steer_arc_is_circle_of_radius_l_over_tan(theta_deg: float) -> None:
    veh = VehicleParams()
    th = math.radians(theta_deg)
    R = veh.l / math.tan(th)
    v, dt = 100.0, 0.05
    pose = Pose(0, 0, 0)
    pts = []
    for _ in range(400):
        pose = step_arc(pose, v, th, dt, veh)
        pts.append((pose.x, pose.y))
    xy = np.array(pts)
    # centre of the circle at (0, R) (turning left)
    assert np.hypot(xy[:, 0], xy[:, 1] - R) == pytest.approx(np.full(len(xy), R), abs=1e-6)
    s = 400 * v * dt
    assert pose.phi == pytest.approx(s / R)
    assert turning_radius(th, veh) == pytest.approx(R)


def test_quarter_circle_hand_value() -> None:
    veh = VehicleParams()
    R = veh.R_min
    ds = math.pi / 2 * R
    p = step_arc(Pose(0, 0, 0), ds, veh.theta_max, 1.0, VehicleParams(v_max=1e4))
    assert (p.x, p.y, p.phi) == pytest.approx((R, R, math.pi / 2))
    back = step_arc(Pose(0, 0, 0), -ds, -veh.theta_max, 1.0, VehicleParams(v_max=1e4))
    # reversing with right lock: centre (0, -R), heading turns +pi/2 ... ends at (-R, -R)
    assert (back.x, back.y, back.phi) == pytest.approx((-R, -R, math.pi / 2))


def test_straight_line() -> None:
    veh = VehicleParams()
    p = step_arc(Pose(1, 2, math.pi / 4), 100, 0.0, 2.0, veh)
    assert (p.x, p.y, p.phi) == pytest.approx((1 + 200 / math.sqrt(2), 2 + 200 / math.sqrt(2),
                                               math.pi / 4))


def test_euler_converges_to_arc_first_order() -> None:
    veh = VehicleParams()
    T, v, th = 4.0, 150.0, math.radians(25)
    exact = step_arc(Pose(0, 0, 0), v, th, T, veh)
    errs = []
    for n in (50, 100, 200, 400):
        p = Pose(0, 0, 0)
        for _ in range(n):
            p = step_euler(p, v, th, T / n, veh)
        errs.append(math.hypot(p.x - exact.x, p.y - exact.y))
    assert errs[-1] < 1.0
    for a, b in zip(errs, errs[1:], strict=False):
        assert b / a == pytest.approx(0.5, abs=0.05)  # halving dt halves the error


def test_limits() -> None:
    veh = VehicleParams(v_max=200.0, steer_rate_max=1.0)
    u = limit_command(500.0, 1.0, veh, 0.1)
    assert (u.speed, u.steer) == pytest.approx((200.0, math.radians(30)))
    u = limit_command(-500.0, -1.0, veh, 0.1, steer_prev=0.0)
    assert (u.speed, u.steer) == pytest.approx((-200.0, -0.1))  # 1 rad/s * 0.1 s
    p = step_arc(Pose(0, 0, 0), 1e6, 10.0, 1.0, VehicleParams())
    assert p.phi == pytest.approx(VehicleParams().v_max / VehicleParams().R_min)


def test_numpy_versions_match_scalar() -> None:
    rng = np.random.default_rng(1)
    veh = VehicleParams()
    x, y, phi = rng.uniform(-1e3, 1e3, (3, 50))
    v = rng.uniform(-300, 300, 50)
    st = rng.uniform(-0.7, 0.7, 50)
    xa, ya, pa = step_arc_np(x, y, phi, v, st, 0.3, veh.l, theta_max=veh.theta_max,
                             v_max=veh.v_max)
    xe, ye, pe = step_euler_np(x, y, phi, v, st, 0.3, veh.l, theta_max=veh.theta_max,
                               v_max=veh.v_max)
    for i in range(50):
        a = step_arc(Pose(x[i], y[i], phi[i]), v[i], st[i], 0.3, veh)
        e = step_euler(Pose(x[i], y[i], phi[i]), v[i], st[i], 0.3, veh)
        assert (xa[i], ya[i], pa[i]) == pytest.approx(a.as_tuple(), abs=1e-9)
        assert (xe[i], ye[i], pe[i]) == pytest.approx(e.as_tuple(), abs=1e-9)
    corners = footprint_corners_np(x, y, phi, veh)
    assert corners.shape == (50, 4, 2)
    assert corners[7] == pytest.approx(veh.corners(Pose(x[7], y[7], phi[7])))


def test_wrap_angle() -> None:
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-0.1) == pytest.approx(-0.1)
    assert wrap_angle(2 * math.pi + 0.2) == pytest.approx(0.2)
    assert wrap_angle_np([math.pi, -math.pi, 0.5]) == pytest.approx([math.pi, math.pi, 0.5])


@pytest.mark.parametrize(
    "kw", [{"W": 0}, {"L": -1}, {"b": 500}, {"l": 450}, {"theta_max": 2.0}, {"v_max": math.nan},
           {"steer_rate_max": 0.0}]
)
def test_bad_params(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        VehicleParams(**kw)
