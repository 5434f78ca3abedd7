"""Vehicle geometry and kinematics: the bicycle model of the paper (Eq. 3, 4).

Conventions (``docs/conventions.md``): units mm, s, rad; the vehicle reference is the
rear-axle centre; the heading ``phi`` is measured from +x counter-clockwise;
a positive steering angle ``theta`` turns left. The body occupies
``x in [-b, L - b]``, ``y in [-W/2, W/2]`` in the vehicle frame.

Scalar functions take and return :class:`Pose`; the ``*_np`` functions take
arrays (any broadcastable shapes) so a batch engine can step thousands of
vehicles at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VehicleParams:
    """Dimensions and actuator limits of the car-like robot.

    Defaults are the scaled vehicle of the paper, Table 2.

    Attributes
    ----------
    W : float
        Body width [mm].
    L : float
        Body length [mm].
    l : float
        Wheelbase, distance between the axles [mm].
    b : float
        Rear overhang, rear axle to rear bumper [mm].
    theta_max : float
        Steering limit, ``|theta| <= theta_max`` [rad].
    v_max : float
        Speed limit, ``|v| <= v_max`` [mm/s] (not in the paper; our choice).
    steer_rate_max : float or None
        Steering-rate limit [rad/s]; ``None`` means the steering follows the
        command instantly (the paper's model).
    track : float or None
        Lateral distance between the left and right wheels [mm], used only
        for drawing the wheel traces; ``None`` means ``W``.
    """

    W: float = 260.0
    L: float = 480.0
    l: float = 335.0  # noqa: E741 - the paper's symbol
    b: float = 65.0
    theta_max: float = math.radians(30.0)
    v_max: float = 500.0
    steer_rate_max: float | None = None
    track: float | None = None

    def __post_init__(self) -> None:
        for name in ("W", "L", "l", "v_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"VehicleParams.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.b) and 0 <= self.b < self.L):
            raise ValueError(f"VehicleParams.b must be in [0, L), got {self.b!r}")
        if self.l > self.L - self.b:
            raise ValueError("VehicleParams.l must not exceed L - b (front axle inside the body)")
        if not (0 < self.theta_max < math.pi / 2):
            raise ValueError(
                f"VehicleParams.theta_max must be in (0, pi/2), got {self.theta_max!r}"
            )
        if self.steer_rate_max is not None and not (self.steer_rate_max > 0):
            raise ValueError("VehicleParams.steer_rate_max must be > 0 or None")

    @property
    def R_min(self) -> float:
        """Minimum turning radius of the rear-axle centre, ``l / tan(theta_max)`` [mm]."""
        return self.l / math.tan(self.theta_max)

    @property
    def front_overhang(self) -> float:
        """Front axle to front bumper, ``L - l - b`` [mm]."""
        return self.L - self.l - self.b

    @property
    def centre_offset(self) -> float:
        """Distance from the rear-axle reference forward to the body centre, ``L/2 - b`` [mm]."""
        return self.L / 2 - self.b

    def body_corners(self) -> FloatArray:
        """Body corners in the vehicle frame [mm], shape (4, 2), counter-clockwise.

        Order: rear-right, front-right, front-left, rear-left.
        """
        hw = self.W / 2
        return np.array(
            [[-self.b, -hw], [self.L - self.b, -hw], [self.L - self.b, hw], [-self.b, hw]],
            dtype=float,
        )

    def corners(self, pose: Pose) -> FloatArray:
        """Body corners in the world frame [mm], shape (4, 2), counter-clockwise."""
        c, s = math.cos(pose.phi), math.sin(pose.phi)
        hw = self.W / 2
        xr, xf = -self.b, self.L - self.b
        x, y = pose.x, pose.y
        return np.array(
            [
                [x + c * xr + s * hw, y + s * xr - c * hw],
                [x + c * xf + s * hw, y + s * xf - c * hw],
                [x + c * xf - s * hw, y + s * xf + c * hw],
                [x + c * xr - s * hw, y + s * xr + c * hw],
            ]
        )

    def footprint(self, pose: Pose) -> shapely.Polygon:
        """Body outline at ``pose`` as a shapely polygon [mm]."""
        return shapely.Polygon(self.corners(pose))

    def wheel_points(self, pose: Pose) -> dict[str, tuple[float, float]]:
        """World positions [mm] of the four wheel centres.

        Keys ``RL, RR, FL, FR``; the rear wheels are on the rear axle, the
        front ones ``l`` ahead, laterally at ``+-track/2``.
        """
        half = (self.track if self.track is not None else self.W) / 2
        local = {"RL": (0.0, half), "RR": (0.0, -half), "FL": (self.l, half), "FR": (self.l, -half)}
        return {k: pose.to_world(px, py) for k, (px, py) in local.items()}

    def body_centre(self, pose: Pose) -> tuple[float, float]:
        """World position [mm] of the body centre (midpoint of the footprint)."""
        return pose.to_world(self.centre_offset, 0.0)


@dataclass(frozen=True)
class Pose:
    """Pose of the rear-axle reference.

    Attributes
    ----------
    x, y : float
        Position [mm] in the world frame.
    phi : float
        Heading [rad] from +x, counter-clockwise. Kept continuous (not
        wrapped) so that turning is traceable; the compass wraps.
    """

    x: float
    y: float
    phi: float

    def to_world(self, px: float, py: float) -> tuple[float, float]:
        """Map a vehicle-frame point [mm] to the world frame [mm]."""
        c, s = math.cos(self.phi), math.sin(self.phi)
        return (self.x + c * px - s * py, self.y + s * px + c * py)

    def as_tuple(self) -> tuple[float, float, float]:
        """``(x [mm], y [mm], phi [rad])``."""
        return (self.x, self.y, self.phi)


@dataclass(frozen=True)
class AppliedCommand:
    """Speed and steering after the actuator limits.

    Attributes
    ----------
    speed : float
        Applied rear-axle speed [mm/s].
    steer : float
        Applied steering angle [rad].
    """

    speed: float
    steer: float


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]."""
    return math.pi - ((math.pi - a) % (2 * math.pi))


def wrap_angle_np(a: ArrayLike) -> FloatArray:
    """Vectorised :func:`wrap_angle`: wrap angles [rad] to (-pi, pi]."""
    arr = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - arr, 2 * np.pi)


def limit_command(
    speed: float,
    steer: float,
    params: VehicleParams,
    dt: float,
    steer_prev: float | None = None,
) -> AppliedCommand:
    """Apply the actuator limits to a command.

    Parameters
    ----------
    speed : float
        Commanded speed [mm/s]; clipped to ``[-v_max, v_max]``.
    steer : float
        Commanded steering [rad]; rate-limited to ``steer_prev +-
        steer_rate_max * dt`` (when both are given) then clipped to
        ``[-theta_max, theta_max]``.
    params : VehicleParams
        Limits.
    dt : float
        Step length [s] (for the rate limit).
    steer_prev : float, optional
        Steering applied on the previous step [rad].

    Returns
    -------
    AppliedCommand
        The command the actuators realise during the step.
    """
    v = min(max(speed, -params.v_max), params.v_max)
    th = steer
    if params.steer_rate_max is not None and steer_prev is not None:
        dmax = params.steer_rate_max * dt
        th = min(max(th, steer_prev - dmax), steer_prev + dmax)
    th = min(max(th, -params.theta_max), params.theta_max)
    return AppliedCommand(v, th)


def step_euler(
    pose: Pose,
    speed: float,
    steer: float,
    dt: float,
    params: VehicleParams,
    steer_prev: float | None = None,
) -> Pose:
    """One explicit-Euler step of Eq. 3 as in Eq. 4 of the paper.

    Parameters
    ----------
    pose : Pose
        Pose at step k.
    speed : float
        Commanded speed [mm/s] (limits applied, see :func:`limit_command`).
    steer : float
        Commanded steering [rad] (limits applied).
    dt : float
        Step length [s].
    params : VehicleParams
        Wheelbase and limits.
    steer_prev : float, optional
        Steering of the previous step [rad], for the steering-rate limit.

    Returns
    -------
    Pose
        Pose at step k+1.
    """
    u = limit_command(speed, steer, params, dt, steer_prev)
    c, s = math.cos(pose.phi), math.sin(pose.phi)
    return Pose(
        pose.x + u.speed * c * dt,
        pose.y + u.speed * s * dt,
        pose.phi + u.speed * math.tan(u.steer) / params.l * dt,
    )


def _sinc(u: float) -> float:
    """``sin(u)/u`` with the limit 1 at 0."""
    if abs(u) < 1e-6:
        return 1.0 - u * u / 6.0
    return math.sin(u) / u


def step_arc(
    pose: Pose,
    speed: float,
    steer: float,
    dt: float,
    params: VehicleParams,
    steer_prev: float | None = None,
) -> Pose:
    """Exact integration of Eq. 3 over ``dt`` for constant (limited) inputs.

    The rear-axle centre moves on a circle of radius ``l / tan(theta)`` (or a
    straight line for ``theta = 0``); the chord form used here is exact and
    numerically stable for any curvature.

    Parameters
    ----------
    pose : Pose
        Pose at the start of the step.
    speed : float
        Commanded speed [mm/s] (limits applied, see :func:`limit_command`).
    steer : float
        Commanded steering [rad] (limits applied).
    dt : float
        Step length [s].
    params : VehicleParams
        Wheelbase and limits.
    steer_prev : float, optional
        Steering of the previous step [rad], for the steering-rate limit.

    Returns
    -------
    Pose
        Pose at the end of the step.
    """
    u = limit_command(speed, steer, params, dt, steer_prev)
    ds = u.speed * dt
    dphi = ds * math.tan(u.steer) / params.l
    chord = ds * _sinc(dphi / 2)
    mid = pose.phi + dphi / 2
    return Pose(pose.x + chord * math.cos(mid), pose.y + chord * math.sin(mid), pose.phi + dphi)


def _limits_np(
    v: ArrayLike,
    steer: ArrayLike,
    theta_max: float | None,
    v_max: float | None,
) -> tuple[FloatArray, FloatArray]:
    va = np.asarray(v, dtype=float)
    sa = np.asarray(steer, dtype=float)
    if v_max is not None:
        va = np.clip(va, -v_max, v_max)
    if theta_max is not None:
        sa = np.clip(sa, -theta_max, theta_max)
    return va, sa


def step_euler_np(
    x: ArrayLike,
    y: ArrayLike,
    phi: ArrayLike,
    v: ArrayLike,
    steer: ArrayLike,
    dt: float,
    l: float,  # noqa: E741
    *,
    theta_max: float | None = None,
    v_max: float | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Vectorised Euler step (Eq. 4) for arrays of poses.

    Parameters
    ----------
    x, y : array_like
        Rear-axle positions [mm].
    phi : array_like
        Headings [rad].
    v : array_like
        Speeds [mm/s].
    steer : array_like
        Steering angles [rad].
    dt : float
        Step length [s].
    l : float
        Wheelbase [mm].
    theta_max : float, optional
        Steering clip [rad]; ``None`` means no clipping.
    v_max : float, optional
        Speed clip [mm/s]; ``None`` means no clipping.

    Returns
    -------
    tuple of ndarray
        ``(x, y, phi)`` after the step, broadcast shape.
    """
    va, sa = _limits_np(v, steer, theta_max, v_max)
    xa, ya, pa = (np.asarray(a, dtype=float) for a in (x, y, phi))
    return (
        xa + va * np.cos(pa) * dt,
        ya + va * np.sin(pa) * dt,
        pa + va * np.tan(sa) / l * dt,
    )


def step_arc_np(
    x: ArrayLike,
    y: ArrayLike,
    phi: ArrayLike,
    v: ArrayLike,
    steer: ArrayLike,
    dt: float,
    l: float,  # noqa: E741
    *,
    theta_max: float | None = None,
    v_max: float | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Vectorised exact-arc step for arrays of poses (see :func:`step_arc`).

    Parameters
    ----------
    x, y : array_like
        Rear-axle positions [mm].
    phi : array_like
        Headings [rad].
    v : array_like
        Speeds [mm/s].
    steer : array_like
        Steering angles [rad].
    dt : float
        Step length [s].
    l : float
        Wheelbase [mm].
    theta_max : float, optional
        Steering clip [rad]; ``None`` means no clipping.
    v_max : float, optional
        Speed clip [mm/s]; ``None`` means no clipping.

    Returns
    -------
    tuple of ndarray
        ``(x, y, phi)`` after the step, broadcast shape.
    """
    va, sa = _limits_np(v, steer, theta_max, v_max)
    xa, ya, pa = (np.asarray(a, dtype=float) for a in (x, y, phi))
    ds = va * dt
    dphi = ds * np.tan(sa) / l
    chord = ds * np.sinc(dphi / (2 * np.pi))  # np.sinc(z) = sin(pi z)/(pi z)
    mid = pa + dphi / 2
    return xa + chord * np.cos(mid), ya + chord * np.sin(mid), pa + dphi


def footprint_corners_np(
    x: ArrayLike, y: ArrayLike, phi: ArrayLike, params: VehicleParams
) -> FloatArray:
    """Body corners [mm] of many poses, shape ``(..., 4, 2)``, counter-clockwise.

    Parameters
    ----------
    x, y : array_like
        Rear-axle positions [mm].
    phi : array_like
        Headings [rad].
    params : VehicleParams
        Body dimensions.
    """
    xa, ya, pa = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, phi)))
    local = params.body_corners()  # (4, 2)
    c = np.cos(pa)[..., None]
    s = np.sin(pa)[..., None]
    wx = xa[..., None] + c * local[:, 0] - s * local[:, 1]
    wy = ya[..., None] + s * local[:, 0] + c * local[:, 1]
    return np.stack([wx, wy], axis=-1)


def turning_radius(steer: float, params: VehicleParams) -> float:
    """Radius [mm] of the rear-axle circle for steering ``steer`` [rad]; inf when straight."""
    t = math.tan(steer)
    return math.inf if t == 0 else params.l / abs(t)
