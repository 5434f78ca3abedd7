"""What the geometry reads from the rule table: the domain, the maneuver's roles and the
nominal path to the start (docs/geometry.md §1).

:class:`GeometryConfig` is the domain and layout of the obligations; :func:`read_spec`
turns a table with a ``maneuver`` section into a :class:`Spec` (the start guard, the
guards before it, the nominal path, the arcs and their exits, the vehicle constants), or
raises :class:`GeometryUnavailable` saying what is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from baliza.rules.model import State, Table, Transition


@dataclass(frozen=True)
class GeometryConfig:
    """Domain and layout of the geometry obligations.

    Attributes
    ----------
    d_frac : (float, float)
        Range of ``d`` as fractions of ``W`` (section 5: 15 % to 40 %).
    p_range : (float, float) or None
        Range of ``p`` [mm]; default ``[p_min, 2 L]`` (``p_min`` the table's
        constant of that name, else Eq. 1).
    kerb_gap : float
        Parked cars' right sides to the kerb [mm] (the simulator's default).
    x_front : float or None
        x of the front parked car's rear bumper in the frame of Eq. 5 [mm];
        default ``-b`` (docs/conventions.md: at ``I`` the rear bumpers are level).
    rel_tol : float
        Relative tolerance of the equalities and of the steering limit (the
        float rounding of the table's constants) [-].
    boundary_d : tuple of float
        ``d / W`` at which the boundary is reported.
    replay_offsets : tuple of float
        Offsets [mm] from ``p*(d)`` replayed in the simulator (both sides).
    """

    d_frac: tuple[float, float] = (0.15, 0.40)
    p_range: tuple[float, float] | None = None
    kerb_gap: float = 50.0
    x_front: float | None = None
    rel_tol: float = 1e-9
    boundary_d: tuple[float, ...] = (0.15, 0.20, 0.25, 0.30, 0.35, 0.40)
    replay_offsets: tuple[float, ...] = (-10.0, 10.0)


class GeometryUnavailable(Exception):
    """The table lacks what the geometry needs (message says what)."""


@dataclass(frozen=True)
class Spec:
    """The maneuver as the table writes it, with the domain of the obligations."""

    table: Table
    start: Transition
    earlier: tuple[Transition, ...]
    path: tuple[Transition, ...]
    arc1: State
    arc2: State
    exits: tuple[Transition, ...]
    stops: tuple[Transition, ...]
    gap: str
    lateral: str
    planned: str
    W: float
    L: float
    l: float
    b: float
    theta_max: float
    p_min: float
    d_lo: float
    d_hi: float
    p_lo: float
    p_hi: float
    x_front: float
    cfg: GeometryConfig


def read_spec(table: Table, cfg: GeometryConfig) -> Spec:
    """The :class:`Spec` of ``table`` on the domain of ``cfg``."""
    man = table.maneuver
    if man is None:
        raise GeometryUnavailable(
            "the table has no 'maneuver' section naming the start transition, the two arc "
            "states and the gap/lateral registers; the geometry of Eq. 5 needs it"
        )
    k = table.constants
    missing = [n for n in ("W", "L", "l", "b", "theta_max") if n not in k]
    if missing:
        raise GeometryUnavailable(f"vehicle constants missing: {', '.join(missing)}")
    start = table.transition(man.start)
    path = nominal_path(table, start.source)
    if path is None:
        raise GeometryUnavailable(
            f"the start transition's source state {start.source} is not reachable from the "
            f"initial state {table.initial.name}"
        )
    arc1, arc2 = table.state(man.arcs[0]), table.state(man.arcs[1])
    exits = tuple(t for t in table.outgoing(arc1.name) if t.target == arc2.name)
    W, L, b = float(k["W"]), float(k["L"]), float(k["b"])
    R_min = float(k["l"]) / math.tan(float(k["theta_max"]))
    p_min = float(k["p_min"]) if "p_min" in k else math.sqrt(2 * R_min * W + (L - b) ** 2)
    p_lo, p_hi = cfg.p_range if cfg.p_range is not None else (p_min, 2 * L)
    return Spec(
        table=table,
        start=start,
        earlier=tuple(t for t in table.outgoing(start.source) if t.index < start.index),
        path=path,
        arc1=arc1,
        arc2=arc2,
        exits=exits,
        stops=table.outgoing(arc2.name),
        gap=man.gap,
        lateral=man.lateral,
        planned=man.planned,
        W=W,
        L=L,
        l=float(k["l"]),
        b=b,
        theta_max=float(k["theta_max"]),
        p_min=p_min,
        d_lo=cfg.d_frac[0] * W,
        d_hi=cfg.d_frac[1] * W,
        p_lo=p_lo,
        p_hi=p_hi,
        x_front=-b if cfg.x_front is None else cfg.x_front,
        cfg=cfg,
    )


def nominal_path(table: Table, target: str) -> tuple[Transition, ...] | None:
    """The nominal path from the initial state to ``target``: a shortest path in the state
    graph (breadth first, transitions in file order), e.g. SEARCH -S1.gap-start-> MEASURE
    -S1.gap-found-> POSITION -S2.stop-> PLAN."""
    start = table.initial.name
    prev: dict[str, tuple[str, Transition] | None] = {start: None}
    todo = [start]
    while todo:
        nxt: list[str] = []
        for st in todo:
            for t in table.outgoing(st):
                if t.target not in prev:
                    prev[t.target] = (st, t)
                    nxt.append(t.target)
        todo = nxt
    if target not in prev:
        return None
    out: list[Transition] = []
    node = target
    while (step := prev[node]) is not None:
        node, t = step
        out.append(t)
    return tuple(reversed(out))


def _gap_index(sp: Spec) -> int | None:
    """Index in the nominal path of the last transition assigning the gap register."""
    idx = None
    for i, t in enumerate(sp.path):
        if any(a.register == sp.gap for a in t.assignments):
            idx = i
    return idx


def odometer_on_path(sp: Spec, i: int, p: Any) -> Any:
    """Ideal odometer at the i-th transition of the nominal path: the reference's x in the
    frame of Eq. 5 plus p + L (0 where the gap begins, p where it ends, p + L at I)."""
    g = _gap_index(sp)
    if g is None or i > g:
        return p + sp.L
    return p if i == g else p * 0


def readings(sp: Spec, d: Any) -> dict[str, Any]:
    """Ideal readings along steps 1 and 2: SR1/SF1 look right at the parked row's left side
    (docs/conventions.md), heading 0 (the odometer is :func:`odometer_on_path`)."""
    return {"SR1": sp.W / 2 + d, "SF1": sp.W / 2 + d, "heading": 0.0}
