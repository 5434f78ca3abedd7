"""Laser beams against hand geometry, range limits, quantisation, noise, compass, odometer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baliza.sim import (
    BEAMS,
    CompassModel,
    LidarModel,
    OdometerModel,
    Pose,
    SensorConfig,
    SensorSuite,
    VehicleParams,
    World,
    full_scan,
    true_ranges,
)
from baliza.sim.sensors import beam_ranges_np

W, L, B = 260.0, 480.0, 65.0


def _ranges(world: World, pose: Pose) -> dict[str, float]:
    return dict(zip(BEAMS, true_ranges(pose, world, VehicleParams()), strict=True))


def test_beams_alongside_parked_cars(paper_world: World) -> None:
    # front bumper (x = L - b ahead of the reference) alongside the front car's middle
    pose = Pose(240.0 - (L - B), 0.0, 0.0)
    r = _ranges(paper_world, pose)
    assert r["SF1"] == pytest.approx(W / 2 + 65)  # = 195: right side to parked car side
    # SF2 at -45 deg hits the front car's left side (y = -195) at x = 240 + 195 <= L
    assert r["SF2"] == pytest.approx((W / 2 + 65) * math.sqrt(2))
    # rear bumper at x = 240 - 480 = -240, in the gap: SR1 sees the kerb
    kerb_y = -(W + 65) - W / 2 - 50
    assert r["SR1"] == pytest.approx(-kerb_y)
    # SR2 at -135 deg from (-240, 0): hits the rear car (x <= -900)? y at x = -900 is -660,
    # below the kerb edge, so it hits the kerb first at x = -240 - 505
    assert r["SR2"] == pytest.approx(-kerb_y * math.sqrt(2))
    assert math.isinf(r["SF3"]) and math.isinf(r["SR3"])


def test_sf3_and_sr3_in_the_gap(paper_world: World) -> None:
    # reference exactly on the row centre line in the middle of the gap (p = 900)
    pose = Pose(-450.0 - (L / 2 - B), -(W + 65.0), 0.0)
    r = _ranges(paper_world, pose)
    assert r["SF3"] == pytest.approx(450 - L / 2)  # bumper to bumper, 210
    assert r["SR3"] == pytest.approx(450 - L / 2)
    assert r["SF1"] == pytest.approx(W / 2 + 50)  # kerb gap 50
    assert r["SR1"] == pytest.approx(W / 2 + 50)


def test_heading_rotates_beams(paper_world: World) -> None:
    # turned by +90 deg (facing +y), SF1 looks along +x
    world = World((paper_world.obstacle("front_car"),), Pose(0, 0, 0))
    pose = Pose(-500.0, -(W + 65.0) - (L - B), math.pi / 2)  # front bumper at (-500, row_y)
    r = _ranges(world, pose)
    assert r["SF1"] == pytest.approx(500.0)


def test_no_return_and_range_limits() -> None:
    m = LidarModel()
    out = m.measure(np.array([np.inf, 19.9, 20.0, 4000.0, 4000.5, 1234.4]), None)
    assert np.isnan(out[0]) and np.isnan(out[1]) and np.isnan(out[4])
    assert out[2] == 20.0 and out[3] == 4000.0
    assert out[5] == 1234.0  # 1 mm quantisation


def test_quantisation_of_a_beam() -> None:
    world = World.paper(65.4, 900.0)
    r = SensorSuite(world, VehicleParams(), SensorConfig(), None)
    r.update(Pose(240.0 - (L - B), 0.0, 0.0), 0.0)
    assert r.read(0.0)["SF1"] == 195.0  # true 195.4
    coarse = SensorConfig(lidar=LidarModel(resolution=10.0))
    r2 = SensorSuite(world, VehicleParams(), coarse, None)
    r2.update(Pose(240.0 - (L - B), 0.0, 0.0), 0.0)
    assert r2.read(0.0)["SF1"] == 200.0


@pytest.mark.parametrize(
    ("mu", "k", "sigma"), [(500.0, 1.0, 10.0), (1000.0, 1.0, 10.0), (3000.0, 1.0, 30.0),
                          (3000.0, 3.0, 10.0), (600.0, 3.0, 10 / 3)]
)
def test_noise_sigma(mu: float, k: float, sigma: float) -> None:
    m = LidarModel(accuracy_sigmas=k, resolution=0.0)
    assert float(m.sigma(mu)) == pytest.approx(sigma)
    rng = np.random.default_rng(123)
    samples = m.measure(np.full(40_000, mu), rng)
    assert samples.mean() == pytest.approx(mu, abs=4 * sigma / 200)
    assert samples.std() == pytest.approx(sigma, rel=0.02)


def test_compass_wrap_and_sigma() -> None:
    c = CompassModel()
    assert c.measure(math.pi, None) == pytest.approx(math.pi)
    assert c.measure(-math.pi, None) == pytest.approx(math.pi)
    assert c.measure(5 * math.pi / 2, None) == pytest.approx(math.pi / 2)
    rng = np.random.default_rng(7)
    vals = np.array([c.measure(math.pi, rng) for _ in range(20_000)])
    assert np.all((vals > -math.pi) & (vals <= math.pi))
    unwrapped = np.unwrap(vals)
    assert np.std(unwrapped) == pytest.approx(math.radians(0.5), rel=0.03)


def test_odometer_ticks_and_sign(paper_world: World) -> None:
    cfg = SensorConfig(odometer=OdometerModel(tick_mm=5.0))
    s = SensorSuite(paper_world, VehicleParams(), cfg, None)
    for _ in range(7):
        s.update(paper_world.start, 0.0, 3.0)  # 21 mm forward
    assert s.read(0.0)["odometer"] == 20.0
    for _ in range(10):
        s.update(paper_world.start, 0.0, -3.0)  # 30 mm back -> -9 mm
    assert s.read(0.0)["odometer"] == -10.0  # floor to the tick below
    assert s.distance == pytest.approx(-9.0)


def test_odometer_slip_is_seeded(paper_world: World) -> None:
    cfg = SensorConfig(odometer=OdometerModel(tick_mm=0.0, slip_sigma=0.05))

    def total(seed: int) -> float:
        s = SensorSuite(paper_world, VehicleParams(), cfg, np.random.default_rng(seed))
        for _ in range(100):
            s.update(paper_world.start, 0.0, 10.0)
        return s.read(0.0)["odometer"]

    assert total(1) == total(1)
    assert total(1) != total(2)
    assert total(1) == pytest.approx(1000.0, rel=0.05)


def test_scan_hold_at_10hz(paper_world: World) -> None:
    s = SensorSuite(paper_world, VehicleParams(), SensorConfig(), None)
    pose = paper_world.start
    scans = []
    for k in range(26):
        t = k * 0.02
        s.update(Pose(pose.x + 10 * k, 0, 0), t, 10.0)
        scans.append(s.last_scan_t)
    assert sorted(set(scans)) == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])


def test_full_scan_contains_named_beams(paper_world: World) -> None:
    veh = VehicleParams()
    pose = Pose(240.0 - (L - B), 0.0, 0.0)
    front = full_scan(pose, paper_world, veh, "front")
    rear = full_scan(pose, paper_world, veh, "rear")
    assert front.ranges.shape == (667,)
    assert LidarModel().n_beams == 667
    r = _ranges(paper_world, pose)
    # front scanner: index 333 is straight ahead; SF1 at -90 deg = 250 steps to the right
    assert front.ranges[333 - 250] == pytest.approx(round(r["SF1"]))
    assert front.ranges[333 - 125] == pytest.approx(round(r["SF2"]))
    # rear scanner faces back: SR1 (-90 deg vehicle) is +90 deg in its frame
    assert rear.ranges[333 + 250] == pytest.approx(round(r["SR1"]))
    pts = front.points()
    assert pts[333 - 250] == pytest.approx([240.0, -195.0])


def test_batch_ranges_match_scalar(paper_world: World) -> None:
    veh = VehicleParams()
    rng = np.random.default_rng(3)
    x = rng.uniform(-2000, 800, 40)
    y = rng.uniform(-100, 100, 40)
    phi = rng.uniform(-0.5, 0.5, 40)
    batch = beam_ranges_np(x, y, phi, veh, paper_world.segments)
    for i in range(40):
        assert batch[i] == pytest.approx(true_ranges(Pose(x[i], y[i], phi[i]), paper_world, veh))


def test_noise_reproducible_by_seed(paper_world: World) -> None:
    def readings(seed: int) -> dict[str, float]:
        s = SensorSuite(paper_world, VehicleParams(), SensorConfig(),
                        np.random.default_rng(seed))
        s.update(Pose(240.0 - (L - B), 0.0, 0.0), 0.0)
        return s.read(0.0)

    a, b, c = readings(5), readings(5), readings(6)
    assert repr(a) == repr(b)
    assert repr(a) != repr(c)
