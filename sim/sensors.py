"""Sensor models: two Hokuyo URG-04LX laser scanners, a compass, wheel encoders.

Mounting (``docs/conventions.md``): the front scanner sits at the front-bumper centre
``(L - b, 0)`` facing forward, the rear scanner at the rear-bumper centre
``(-b, 0)`` facing backward. Each covers 240 deg in 0.36 deg steps (667 beams,
symmetric about its axis). The six named beams have these vehicle-frame
angles: SF1 -90 deg, SF2 -45 deg, SF3 0 deg (front scanner); SR1 -90 deg,
SR2 -135 deg, SR3 180 deg (rear scanner). All six lie on the beam grid.

Laser model (:class:`LidarModel`): the true range is the distance along the
beam to the nearest obstacle edge (ray casting in numpy, see
:mod:`sim.raycast`). Outside ``[20, 4000] mm`` there is no return
(``NO_RETURN``, NaN). With noise, a Gaussian ``N(mu, sigma(mu)^2)`` is added,
where the datasheet accuracy ``+-10 mm`` (mu <= 1 m) and ``+-1 % of mu``
(beyond) is read as a ``k``-sigma bound: ``sigma(mu) = acc(mu) / k`` with
``k = accuracy_sigmas`` (default 1: the accuracy *is* one standard deviation,
the conservative reading of Fig. 4; set 3 to read it as a 3-sigma bound). The
measured value is quantised to 1 mm and clipped into ``[20, 4000]``. Scans
happen at 10 Hz; readings are held between scans.

Compass: heading plus ``N(0, (0.5 deg)^2)``, wrapped to (-pi, pi].

Odometer: the signed arc length of the rear axle, optionally with relative slip
noise per step, counted in encoder ticks (``tick_mm``, default 1 mm) and
reported as ``tick_mm * floor(s / tick_mm)``.

All randomness comes from the one ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from baliza.sim.faults import FaultInjector
from baliza.sim.protocol import BEAMS, NO_RETURN
from baliza.sim.raycast import Segments, cast_rays
from baliza.sim.vehicle import Pose, VehicleParams, wrap_angle
from baliza.sim.world import World

FloatArray = NDArray[np.float64]

FRONT = "front"
REAR = "rear"

BEAM_ANGLES: dict[str, tuple[str, float]] = {
    "SF1": (FRONT, math.radians(-90.0)),
    "SF2": (FRONT, math.radians(-45.0)),
    "SF3": (FRONT, 0.0),
    "SR1": (REAR, math.radians(-90.0)),
    "SR2": (REAR, math.radians(-135.0)),
    "SR3": (REAR, math.radians(180.0)),
}
"""Named beams: scanner and vehicle-frame angle [rad]."""


def scanner_mounts(vehicle: VehicleParams) -> dict[str, tuple[float, float, float]]:
    """Scanner mounts ``(x [mm], y [mm], facing [rad])`` in the vehicle frame."""
    return {FRONT: (vehicle.L - vehicle.b, 0.0, 0.0), REAR: (-vehicle.b, 0.0, math.pi)}


@dataclass(frozen=True)
class LidarModel:
    """Hokuyo URG-04LX range model (datasheet values).

    Attributes
    ----------
    range_min, range_max : float
        Measurable range [mm]; outside it the beam has no return.
    resolution : float
        Quantisation step of the reported range [mm]; 0 disables it.
    scan_rate_hz : float or None
        Scan frequency [Hz]; readings are held between scans. ``None`` scans
        at every simulator step.
    fov : float
        Angular field of each scanner [rad] (240 deg).
    angular_step : float
        Angle between beams [rad] (0.36 deg).
    near_limit : float
        Range [mm] up to which the absolute accuracy applies (1 m).
    near_accuracy : float
        Absolute accuracy [mm] up to ``near_limit`` (10 mm).
    far_accuracy_rel : float
        Relative accuracy beyond ``near_limit`` (0.01).
    accuracy_sigmas : float
        ``k`` in ``sigma = accuracy / k``: 1 reads the datasheet accuracy as
        one standard deviation, 3 as a 3-sigma bound.
    scan_phase : float
        Time of the first scan [s], in ``[0, 1 / scan_rate_hz)``; the scans follow
        every period after it. The simulator scans at the first step at or after
        a scan time, so with ``dt = 0.02`` s the phases ``0.02 m`` (m = 0..4) give
        every timing of the steps (0: a scan at the start, the default).
    """

    range_min: float = 20.0
    range_max: float = 4000.0
    resolution: float = 1.0
    scan_rate_hz: float | None = 10.0
    fov: float = math.radians(240.0)
    angular_step: float = math.radians(0.36)
    near_limit: float = 1000.0
    near_accuracy: float = 10.0
    far_accuracy_rel: float = 0.01
    accuracy_sigmas: float = 1.0
    scan_phase: float = 0.0

    def __post_init__(self) -> None:
        if not (0 <= self.range_min < self.range_max):
            raise ValueError("LidarModel needs 0 <= range_min < range_max")
        if self.accuracy_sigmas <= 0:
            raise ValueError("LidarModel.accuracy_sigmas must be > 0")
        if self.scan_rate_hz is not None and self.scan_rate_hz <= 0:
            raise ValueError("LidarModel.scan_rate_hz must be > 0 or None")
        period = 0.0 if self.scan_rate_hz is None else 1.0 / self.scan_rate_hz
        if not (self.scan_phase == 0.0 or 0.0 < self.scan_phase < period):
            raise ValueError("LidarModel.scan_phase must be in [0, 1 / scan_rate_hz)")

    @property
    def n_beams(self) -> int:
        """Beams per scan that fit in the field, ``floor(fov / step) + 1`` (667)."""
        return int(math.floor(self.fov / self.angular_step + 1e-9)) + 1

    def scan_angles(self) -> FloatArray:
        """Beam angles [rad] in the scanner's own frame, symmetric about 0."""
        n = self.n_beams
        return np.asarray((np.arange(n) - (n - 1) / 2) * self.angular_step, dtype=float)

    def sigma(self, mu: ArrayLike) -> FloatArray:
        """Standard deviation [mm] of a reading of true range ``mu`` [mm]."""
        m = np.asarray(mu, dtype=float)
        acc = np.where(m <= self.near_limit, self.near_accuracy, self.far_accuracy_rel * m)
        return np.asarray(acc / self.accuracy_sigmas, dtype=float)

    def measure(
        self, true_range: ArrayLike, rng: np.random.Generator | None
    ) -> FloatArray:
        """Turn true ranges [mm] into readings [mm].

        Parameters
        ----------
        true_range : array_like
            Distances along the beams [mm], ``inf`` for no hit.
        rng : numpy.random.Generator or None
            Noise source; ``None`` gives the noise-free (still quantised)
            reading.

        Returns
        -------
        ndarray
            Readings [mm]; NaN (``NO_RETURN``) outside the range.
        """
        mu = np.asarray(true_range, dtype=float)
        valid = (mu >= self.range_min) & (mu <= self.range_max)
        out = np.where(valid, mu, np.nan)
        if rng is not None:
            noise = rng.standard_normal(out.shape)
            out = out + noise * self.sigma(np.where(valid, mu, 0.0))
        if self.resolution > 0:
            out = np.round(out / self.resolution) * self.resolution
        return np.clip(out, self.range_min, self.range_max)


@dataclass(frozen=True)
class CompassModel:
    """Compass of the IMU SBG IG-500.

    Attributes
    ----------
    sigma : float
        Standard deviation of the Gaussian heading noise [rad] (0.5 deg).
    """

    sigma: float = math.radians(0.5)

    def measure(self, phi: float, rng: np.random.Generator | None) -> float:
        """Heading reading [rad] in (-pi, pi] for the true heading ``phi`` [rad]."""
        noise = self.sigma * float(rng.standard_normal()) if rng is not None else 0.0
        return wrap_angle(phi + noise)


@dataclass(frozen=True)
class OdometerModel:
    """Wheel-encoder odometry.

    Attributes
    ----------
    tick_mm : float
        Distance per encoder tick [mm]; 0 disables the quantisation.
    slip_sigma : float
        Relative standard deviation of the travelled distance per step
        (wheel slip), used only with noise on.
    """

    tick_mm: float = 1.0
    slip_sigma: float = 0.0

    def quantise(self, s: float) -> float:
        """Encoder reading [mm] for a measured cumulative distance ``s`` [mm]."""
        if self.tick_mm <= 0:
            return s
        return self.tick_mm * math.floor(s / self.tick_mm + 1e-9)


@dataclass(frozen=True)
class SensorConfig:
    """All sensor models of one vehicle.

    Attributes
    ----------
    lidar : LidarModel
    compass : CompassModel
    odometer : OdometerModel
    beams : tuple of str
        Named beams to simulate (default: the six of the protocol).
    """

    lidar: LidarModel = field(default_factory=LidarModel)
    compass: CompassModel = field(default_factory=CompassModel)
    odometer: OdometerModel = field(default_factory=OdometerModel)
    beams: tuple[str, ...] = BEAMS


def beam_rays(
    pose: Pose, vehicle: VehicleParams, names: tuple[str, ...] = BEAMS
) -> tuple[FloatArray, FloatArray]:
    """World origins [mm] and unit directions of the named beams at ``pose``.

    Returns
    -------
    origins, directions : ndarray, shape (len(names), 2)
    """
    mounts = scanner_mounts(vehicle)
    c, s = math.cos(pose.phi), math.sin(pose.phi)
    origins = np.empty((len(names), 2))
    dirs = np.empty((len(names), 2))
    for i, name in enumerate(names):
        scanner, ang = BEAM_ANGLES[name]
        mx, my, _ = mounts[scanner]
        origins[i] = (pose.x + c * mx - s * my, pose.y + s * mx + c * my)
        a = pose.phi + ang
        dirs[i] = (math.cos(a), math.sin(a))
    return origins, dirs


def true_ranges(
    pose: Pose, world: World, vehicle: VehicleParams, names: tuple[str, ...] = BEAMS
) -> FloatArray:
    """Exact distances [mm] along the named beams; ``inf`` where nothing is hit."""
    o, u = beam_rays(pose, vehicle, names)
    dist, _ = cast_rays(o, u, world.segments)
    return dist


def beam_ranges_np(
    x: ArrayLike,
    y: ArrayLike,
    phi: ArrayLike,
    vehicle: VehicleParams,
    segments: Segments,
    names: tuple[str, ...] = BEAMS,
) -> FloatArray:
    """True beam ranges [mm] for many poses at once (batch engines).

    Parameters
    ----------
    x, y : array_like, shape (N,)
        Rear-axle positions [mm].
    phi : array_like, shape (N,)
        Headings [rad].
    vehicle : VehicleParams
    segments : Segments
        Obstacle edges (``World.segments``).
    names : tuple of str
        Beams to cast.

    Returns
    -------
    ndarray, shape (N, len(names))
        Distances [mm], ``inf`` for no hit (feed to :meth:`LidarModel.measure`).
    """
    xa = np.atleast_1d(np.asarray(x, dtype=float))
    ya = np.atleast_1d(np.asarray(y, dtype=float))
    pa = np.atleast_1d(np.asarray(phi, dtype=float))
    mounts = scanner_mounts(vehicle)
    mx = np.array([mounts[BEAM_ANGLES[n][0]][0] for n in names])
    my = np.array([mounts[BEAM_ANGLES[n][0]][1] for n in names])
    ang = np.array([BEAM_ANGLES[n][1] for n in names])
    c = np.cos(pa)[:, None]
    s = np.sin(pa)[:, None]
    ox = xa[:, None] + c * mx - s * my
    oy = ya[:, None] + s * mx + c * my
    a = pa[:, None] + ang
    origins = np.stack([ox, oy], axis=-1).reshape(-1, 2)
    dirs = np.stack([np.cos(a), np.sin(a)], axis=-1).reshape(-1, 2)
    dist, _ = cast_rays(origins, dirs, segments)
    return dist.reshape(xa.shape[0], len(names))


@dataclass(frozen=True)
class Scan:
    """One full 240-degree scan of a scanner.

    Attributes
    ----------
    origin : tuple of float
        Scanner position [mm] in the world.
    angles : ndarray
        World-frame beam angles [rad].
    ranges : ndarray
        Readings [mm]; NaN for no return.
    """

    origin: tuple[float, float]
    angles: FloatArray
    ranges: FloatArray

    def points(self) -> FloatArray:
        """Hit points [mm], shape (n, 2); NaN rows for no return."""
        ox, oy = self.origin
        return np.stack(
            [ox + self.ranges * np.cos(self.angles), oy + self.ranges * np.sin(self.angles)],
            axis=-1,
        )


def full_scan(
    pose: Pose,
    world: World,
    vehicle: VehicleParams,
    scanner: str = FRONT,
    model: LidarModel | None = None,
    rng: np.random.Generator | None = None,
) -> Scan:
    """All 667 beams of one scanner at ``pose``.

    Parameters
    ----------
    pose : Pose
    world : World
    vehicle : VehicleParams
    scanner : {"front", "rear"}
    model : LidarModel, optional
    rng : numpy.random.Generator, optional
        Noise source; ``None`` for noise-free readings.
    """
    m = model if model is not None else LidarModel()
    mx, my, facing = scanner_mounts(vehicle)[scanner]
    origin = pose.to_world(mx, my)
    angles = pose.phi + facing + m.scan_angles()
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    origins = np.broadcast_to(np.asarray(origin, dtype=float), dirs.shape)
    dist, _ = cast_rays(origins, dirs, world.segments)
    return Scan(origin, angles, m.measure(dist, rng))


class SensorSuite:
    """The sensors of one vehicle during one run (stateful: scan hold, odometer).

    Parameters
    ----------
    world : World
    vehicle : VehicleParams
    config : SensorConfig
    rng : numpy.random.Generator or None
        Noise source; ``None`` for noise-free sensors (quantisation and the
        scan hold still apply).
    faults : FaultInjector, optional
        Faults applied to every reading.

    Notes
    -----
    Call :meth:`update` after every simulator step with the new pose and the
    signed distance travelled, and :meth:`read` at every controller tick.
    """

    def __init__(
        self,
        world: World,
        vehicle: VehicleParams,
        config: SensorConfig,
        rng: np.random.Generator | None,
        faults: FaultInjector | None = None,
    ) -> None:
        self.world = world
        self.vehicle = vehicle
        self.config = config
        self.rng = rng
        self.faults = faults
        self._names = config.beams
        self._period = (
            None if config.lidar.scan_rate_hz is None else 1.0 / config.lidar.scan_rate_hz
        )
        self.reset(world.start)

    def reset(self, pose: Pose) -> None:
        """Forget the scan hold and zero the odometer at ``pose``."""
        self._pose = pose
        self._s_true = 0.0
        self._s_meas = 0.0
        self._next_scan = self.config.lidar.scan_phase
        self._scan_index = 0
        self.last_scan_t = math.nan
        self.ranges = np.full(len(self._names), NO_RETURN)
        self.true = np.full(len(self._names), np.inf)
        if self.faults is not None:
            self.faults.reset()

    def update(self, pose: Pose, t: float, ds: float = 0.0) -> None:
        """Advance to ``pose`` at time ``t`` [s] after travelling ``ds`` [mm].

        Scans the lasers if a scan is due at ``t``.
        """
        self._pose = pose
        if ds != 0.0:
            self._s_true += ds
            slip = self.config.odometer.slip_sigma
            if self.rng is not None and slip > 0:
                ds = ds * (1.0 + slip * float(self.rng.standard_normal()))
            self._s_meas += ds
        if self._period is None or t >= self._next_scan - 1e-9:
            self.true = true_ranges(pose, self.world, self.vehicle, self._names)
            self.ranges = self.config.lidar.measure(self.true, self.rng)
            self.last_scan_t = t
            if self._period is not None:
                self._scan_index += 1
                self._next_scan = self.config.lidar.scan_phase + self._scan_index * self._period

    @property
    def distance(self) -> float:
        """True signed distance travelled by the rear axle [mm]."""
        return self._s_true

    def read(self, t: float) -> dict[str, float]:
        """Readings at controller time ``t`` [s] (see :mod:`sim.protocol`)."""
        out: dict[str, float] = {n: float(r) for n, r in zip(self._names, self.ranges, strict=True)}
        out["heading"] = self.config.compass.measure(self._pose.phi, self.rng)
        out["odometer"] = self.config.odometer.quantise(self._s_meas)
        if self.faults is not None:
            out = self.faults.apply(out, t)
        return out
