"""Property-based checks of the kinematics and the swept-region guarantee."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.sim import (
    CollisionChecker,
    Obstacle,
    Pose,
    VehicleParams,
    World,
    step_arc,
    swept_polygon,
)

VEH = VehicleParams(v_max=2000.0)
speeds = st.floats(-800.0, 800.0, allow_nan=False)
steers = st.floats(-0.6, 0.6, allow_nan=False)
headings = st.floats(-math.pi, math.pi, allow_nan=False)
dts = st.floats(0.001, 0.5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(v=speeds, th=steers, phi=headings, dt=dts)
def test_two_half_steps_equal_one_step(v: float, th: float, phi: float, dt: float) -> None:
    p0 = Pose(12.0, -7.0, phi)
    whole = step_arc(p0, v, th, dt, VEH)
    half = step_arc(step_arc(p0, v, th, dt / 2, VEH), v, th, dt / 2, VEH)
    assert math.isclose(whole.x, half.x, abs_tol=1e-6)
    assert math.isclose(whole.y, half.y, abs_tol=1e-6)
    assert math.isclose(whole.phi, half.phi, abs_tol=1e-9)


@settings(max_examples=40, deadline=None)
@given(v=speeds, th=steers, phi=headings, dt=dts)
def test_swept_polygon_contains_sampled_motion(v: float, th: float, phi: float,
                                               dt: float) -> None:
    p0 = Pose(0.0, 0.0, phi)
    swept = swept_polygon(p0, step_arc(p0, v, th, dt, VEH), VEH).buffer(1e-6)
    for tau in np.linspace(0.0, dt, 25):
        assert swept.covers(VEH.footprint(step_arc(p0, v, th, float(tau), VEH)))


@settings(max_examples=40, deadline=None)
@given(v=speeds, th=steers, phi=headings, frac=st.floats(0.05, 0.95))
def test_any_point_passed_over_is_reported(v: float, th: float, phi: float, frac: float) -> None:
    """A tiny obstacle placed where a body corner passes mid-step is always caught."""
    dt = 0.4
    p0 = Pose(0.0, 0.0, phi)

    def at(tau: float) -> Pose:
        return step_arc(p0, v, th, tau, VEH)

    corner = VEH.corners(at(frac * dt))[1]
    dot = shapely.Point(*corner).buffer(0.2)
    world = World((Obstacle("dot", dot),), p0)
    contact = CollisionChecker(world, VEH).check_step(at, dt)
    assert contact is not None
    assert contact.t <= frac * dt + 1e-6
