"""Figures of a run: the trajectory (like the paper's Fig. 10) and the sensor time series.

matplotlib is imported inside the functions and only its object API
(:class:`matplotlib.figure.Figure`, no ``pyplot``) is used: importing
:mod:`sim` loads no plotting code, and drawing needs no display and changes
no global backend state. The output format follows the file suffix
(``.png``, ``.svg`` or ``.pdf``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from baliza.sim.protocol import BEAMS
from baliza.sim.sensors import BEAM_ANGLES, LidarModel, scanner_mounts
from baliza.sim.vehicle import Pose, VehicleParams
from baliza.sim.world import PaperLayout, World

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from baliza.sim.loop import Outcome
    from baliza.sim.trace import Trace

FloatArray = NDArray[np.float64]

FORMATS = (".png", ".svg", ".pdf")
_KIND_COLOUR = {"vehicle": "#8c9db5", "obstacle": "#c98b6b", "kerb": "#9a9a9a"}
_BEAM_COLOUR = {"SF1": "tab:red", "SF2": "tab:orange", "SF3": "tab:olive",
                "SR1": "tab:blue", "SR2": "tab:cyan", "SR3": "tab:purple"}


@dataclass(frozen=True)
class Eq5Circles:
    """The S-shaped path of Eq. 5 from a start pose ``I``.

    Attributes
    ----------
    I, M, F : tuple of float
        Start, tangent point and goal of the rear-axle reference [mm].
    O_I, O_F : tuple of float
        Centres of the two circles [mm].
    R : float
        Radius of both circles, ``((W + d)^2 + p^2) / (4 (W + d))`` [mm].
    """

    I: tuple[float, float]  # noqa: E741 - the paper's symbol
    M: tuple[float, float]
    F: tuple[float, float]
    O_I: tuple[float, float]
    O_F: tuple[float, float]
    R: float


def eq5_circles(start: tuple[float, float], W: float, d: float, p: float) -> Eq5Circles:
    """Eq. 5 of the paper translated to the start point ``I = (x0, y0)`` [mm].

    ``O_I = (x0, y0 - R)``, ``O_F = (x0 - p, y0 - (W + d) + R)``,
    ``F = (x0 - p, y0 - (W + d))``, ``M`` the midpoint of ``I`` and ``F``.
    """
    x0, y0 = start
    h = W + d
    R = (h * h + p * p) / (4 * h)
    return Eq5Circles(
        I=(x0, y0),
        M=(x0 - p / 2, y0 - h / 2),
        F=(x0 - p, y0 - h),
        O_I=(x0, y0 - R),
        O_F=(x0 - p, y0 - h + R),
        R=R,
    )


def _check_path(path: str | Path) -> Path:
    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise ValueError(f"plot file must end in one of {FORMATS}, got {p.name!r}")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def _auto_start(outcome: Outcome) -> Pose | None:
    """Pose where the vehicle first starts reversing (end of positioning), if any."""
    tr = outcome.trace
    if tr is None or len(tr) == 0:
        return None
    idx = np.nonzero(tr.speed < 0)[0]
    if idx.size == 0:
        return None
    i = int(idx[0])
    return Pose(float(tr.x[i]), float(tr.y[i]), float(tr.phi[i]))


def plot_trajectory(
    outcome: Outcome,
    world: World,
    path: str | Path,
    *,
    vehicle: VehicleParams | None = None,
    every_s: float = 1.0,
    circles_from: Pose | Literal["auto"] | None = "auto",
    beams_at: Sequence[float] = (),
    title: str | None = None,
    lidar: LidarModel | None = None,
) -> Path:
    """Draw the run like the paper's Fig. 10 and save it.

    Parameters
    ----------
    outcome : Outcome
        A run with a trace (``record=True``).
    world : World
        The world of the run (obstacles, kerb, layout for Eq. 5).
    path : str or Path
        Output file; ``.png``, ``.svg`` or ``.pdf``.
    vehicle : VehicleParams, optional
        Default ``world.vehicle``.
    every_s : float
        Interval [s] between drawn footprints.
    circles_from : Pose, "auto" or None
        ``I`` of Eq. 5 (the pose where positioning ended). ``"auto"`` takes
        the pose where the vehicle first reverses; ``None`` draws no circles.
        Circles need a paper layout (``world.layout``) for ``d`` and ``p``.
    beams_at : sequence of float
        Times [s] at which the six named beams are drawn (to their true hit
        point, dashed to the maximum range when there is no return).
    title : str, optional
    lidar : LidarModel, optional
        For the maximum range of the drawn beams.

    Returns
    -------
    Path
        The written file.
    """
    from matplotlib.figure import Figure

    out = _check_path(path)
    veh = vehicle if vehicle is not None else world.vehicle
    lid = lidar if lidar is not None else LidarModel()
    tr = outcome.trace
    fig = Figure(figsize=(11, 6), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    ax.set_aspect("equal")

    _draw_obstacles(ax, world)
    poses, corners = _draw_path(ax, outcome, veh)
    _draw_footprints(ax, outcome, poses, veh, every_s)
    start = _auto_start(outcome) if circles_from == "auto" else circles_from
    if start is not None and world.layout is not None:
        _draw_eq5(ax, start, world.layout, veh)
    if tr is not None and len(tr) and beams_at:
        _draw_beams(ax, tr, poses, veh, lid, beams_at)

    _frame(ax, corners, world)
    ax.set_title(title or f"outcome: {outcome.kind}  (t = {outcome.time_s:.2f} s)")
    fig.savefig(out)
    return out


def _draw_obstacles(ax: Axes, world: World) -> None:
    """The obstacles, filled by kind, named (the kerb unnamed)."""
    from matplotlib.patches import Polygon as MplPolygon

    for ob in world.obstacles:
        for part in getattr(ob.polygon, "geoms", [ob.polygon]):
            xy = np.asarray(part.exterior.coords)
            ax.add_patch(MplPolygon(xy, closed=True, fc=_KIND_COLOUR.get(ob.kind, "#cccccc"),
                                    ec="black", lw=0.8, alpha=0.8, zorder=1))
        c = ob.polygon.centroid
        if ob.kind != "kerb":
            ax.annotate(ob.name, (c.x, c.y), ha="center", va="center", fontsize=7, zorder=5)


def _draw_path(ax: Axes, outcome: Outcome, veh: VehicleParams) -> tuple[list[Pose], FloatArray]:
    """The rear-axle path, the body corners' and the wheels' tracks.

    Returns the poses drawn (the trace's and the final pose) and their body
    corners ``(n, 4, 2)`` [mm].
    """
    tr = outcome.trace
    poses: list[Pose] = []
    if tr is not None and len(tr):
        poses = [Pose(float(a), float(b), float(c)) for a, b, c in zip(tr.x, tr.y, tr.phi,
                                                                       strict=True)]
    poses.append(outcome.final_pose)
    xs = np.array([p.x for p in poses])
    ys = np.array([p.y for p in poses])
    ax.plot(xs, ys, color="black", lw=1.2, label="rear-axle reference", zorder=4)
    corners = np.array([veh.corners(p) for p in poses])  # (n, 4, 2)
    for k in range(4):
        ax.plot(corners[:, k, 0], corners[:, k, 1], lw=0.6, ls=":", color="tab:gray",
                label="body corners" if k == 0 else None, zorder=3)
    wheels = [veh.wheel_points(p) for p in poses]
    for k, key in enumerate(("RL", "RR", "FL", "FR")):
        w = np.array([wp[key] for wp in wheels])
        ax.plot(w[:, 0], w[:, 1], lw=0.7, color="tab:green", alpha=0.7,
                label="wheels" if k == 0 else None, zorder=3)
    return poses, corners


def _draw_footprints(ax: Axes, outcome: Outcome, poses: Sequence[Pose], veh: VehicleParams,
                     every_s: float) -> None:
    """Footprint outlines every ``every_s`` [s] and the filled final pose."""
    from matplotlib.patches import Polygon as MplPolygon

    tr = outcome.trace
    if tr is not None and len(tr):
        t_marks = np.arange(0.0, float(tr.t[-1]) + 1e-9, max(every_s, 1e-6))
        idx = np.unique(np.searchsorted(tr.t, t_marks).clip(0, len(tr) - 1))
        for i in idx:
            xy = veh.corners(poses[int(i)])
            ax.add_patch(MplPolygon(xy, closed=True, fill=False, ec="tab:blue", lw=0.5,
                                    alpha=0.5, zorder=2))
    ax.add_patch(MplPolygon(veh.corners(outcome.final_pose), closed=True, fc="tab:blue",
                            ec="navy", alpha=0.35, zorder=4, label="final pose"))


def _draw_eq5(ax: Axes, start: Pose, layout: PaperLayout, veh: VehicleParams) -> None:
    """The two circles of Eq. 5 from ``start`` and the points I, M, F."""
    from matplotlib.patches import Circle

    eq = eq5_circles((start.x, start.y), veh.W, layout.d, layout.p)
    for centre, name in ((eq.O_I, "O_I"), (eq.O_F, "O_F")):
        ax.add_patch(Circle(centre, eq.R, fill=False, ec="tab:red", lw=0.8, ls="--",
                            zorder=3))
        ax.plot(*centre, "+", color="tab:red")
        ax.annotate(name, centre, fontsize=7, color="tab:red")
    for pt, name in ((eq.I, "I"), (eq.M, "M"), (eq.F, "F")):
        ax.plot(*pt, "o", ms=3, color="tab:red", zorder=6)
        ax.annotate(name, pt, fontsize=8, color="tab:red", xytext=(3, 3),
                    textcoords="offset points")


def _draw_beams(ax: Axes, tr: Trace, poses: Sequence[Pose], veh: VehicleParams,
                lid: LidarModel, beams_at: Sequence[float]) -> None:
    """The six named beams at the times ``beams_at`` [s]: to the hit, dashed without return."""
    mounts = scanner_mounts(veh)
    for tb in beams_at:
        i = int(np.clip(np.searchsorted(tr.t, tb), 0, len(tr) - 1))
        pose = poses[i]
        for name in BEAMS:
            if name not in tr.true_ranges:
                continue
            scanner, ang = BEAM_ANGLES[name]
            ox, oy = pose.to_world(*mounts[scanner][:2])
            r = float(tr.true_ranges[name][i])
            hit = lid.range_min <= r <= lid.range_max
            rr = r if hit else lid.range_max
            a = pose.phi + ang
            ax.plot([ox, ox + rr * math.cos(a)], [oy, oy + rr * math.sin(a)],
                    color=_BEAM_COLOUR[name], lw=0.8, ls="-" if hit else "--", zorder=5)
            if hit:
                ax.plot(ox + rr * math.cos(a), oy + rr * math.sin(a), ".", ms=4,
                        color=_BEAM_COLOUR[name], zorder=6)


def _frame(ax: Axes, corners: FloatArray, world: World) -> None:
    """Axis limits around the path and the obstacles (not the kerb's length), labels, legend."""
    allx = np.concatenate([corners[..., 0].ravel(), [world.start.x]])
    ally = np.concatenate([corners[..., 1].ravel(), [world.start.y]])
    for ob in world.obstacles:
        if ob.kind == "kerb":
            continue
        x0, y0, x1, y1 = ob.polygon.bounds
        allx = np.concatenate([allx, [x0, x1]])
        ally = np.concatenate([ally, [y0, y1]])
    if world.layout is not None and world.layout.kerb_y is not None:
        ally = np.concatenate([ally, [world.layout.kerb_y - 100]])
    pad = 150.0
    ax.set_xlim(float(allx.min()) - pad, float(allx.max()) + pad)
    ax.set_ylim(float(ally.min()) - pad, float(ally.max()) + pad)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=7)


def plot_sensors(
    outcome: Outcome,
    path: str | Path,
    *,
    beams: Sequence[str] = BEAMS,
    title: str | None = None,
) -> Path:
    """Sensor and command time series of a run, with the controller states.

    Panels: the laser readings [mm] (gaps where there was no return), the
    compass heading [deg], the odometer [mm], and the commanded and applied
    speed [mm/s] and steering [deg]. State changes are marked with vertical
    lines and names.

    Parameters
    ----------
    outcome : Outcome
        A run with a trace.
    path : str or Path
        Output file; ``.png``, ``.svg`` or ``.pdf``.
    beams : sequence of str
        Beams to show.
    title : str, optional

    Returns
    -------
    Path
        The written file.
    """
    from matplotlib.figure import Figure

    out = _check_path(path)
    tr = outcome.trace
    if tr is None:
        raise ValueError("the outcome has no trace (run with record=True)")
    fig = Figure(figsize=(10, 9), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    t = tr.t
    for name in beams:
        axes[0].plot(t, tr.readings[name], lw=0.9, label=name, color=_BEAM_COLOUR.get(name))
    axes[0].set_ylabel("laser [mm]")
    axes[0].legend(ncol=6, fontsize=7, loc="upper right")
    axes[1].plot(t, np.degrees(tr.readings["heading"]), lw=0.9, label="compass")
    axes[1].plot(t, np.degrees(tr.phi), lw=0.7, ls="--", label="true heading")
    axes[1].set_ylabel("heading [deg]")
    axes[1].legend(fontsize=7)
    axes[2].plot(t, tr.readings["odometer"], lw=0.9)
    axes[2].set_ylabel("odometer [mm]")
    axes[3].plot(t, tr.cmd_speed, lw=0.9, label="speed cmd [mm/s]")
    axes[3].plot(t, tr.speed, lw=0.7, ls="--", label="speed applied [mm/s]")
    ax_s = axes[3].twinx()
    ax_s.plot(t, np.degrees(tr.cmd_steer), lw=0.9, color="tab:red", label="steer cmd [deg]")
    ax_s.plot(t, np.degrees(tr.steer), lw=0.7, ls="--", color="tab:pink",
              label="steer applied [deg]")
    ax_s.set_ylabel("steer [deg]")
    axes[3].set_ylabel("speed [mm/s]")
    axes[3].set_xlabel("t [s]")
    axes[3].legend(fontsize=7, loc="upper left")
    ax_s.legend(fontsize=7, loc="upper right")
    prev: str | None = None
    for ti, st in zip(t, tr.state, strict=True):
        if st != prev:
            for ax in axes:
                ax.axvline(float(ti), color="gray", lw=0.5, ls=":")
            axes[0].annotate(st, (float(ti), 1.0), xycoords=("data", "axes fraction"),
                             fontsize=7, rotation=90, va="top", ha="right")
            prev = st
    for ax in axes:
        ax.grid(True, lw=0.3)
    fig.suptitle(title or f"sensors, outcome: {outcome.kind}")
    fig.savefig(out)
    return out
