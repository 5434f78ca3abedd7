"""Geometry obligations of the S-shaped maneuver (Eq. 1 and Eq. 5 of the seed paper).

Everything is read from the rule table (one source of truth), through its
``maneuver`` roles:

* the **registers at I**: the assignments of the transitions on the nominal (shortest)
  path from the initial state to the start transition's source (``S1.gap-start``,
  ``S1.gap-found``, ``S2.stop``), run in order on the ideal readings
  (``SR1 = SF1 = W/2 + d``, ``heading = 0``, odometer 0 / p / p + L before / at /
  after the transition assigning the gap register, which is then set to the true ``p``);
* the **planned length** ``maneuver.length`` (default the gap): ``F = (-q, -(W + d))``;
* the **start guard** (``S3.go``: ``R >= R_min``), together with the negations
  of the guards of the same state that come before it (priority);
* the **arcs' steering** (``ARC1``: ``-atan(l/R)``, ``ARC2``: ``atan(l/R)``); the
  radius of an arc is ``l / tan|steer|`` (bicycle model, Eq. 3);
* the **arc-1 exit guard** (``S3.at-M``: ``heading - phi0 >= asin(p / (2R))``, or on the
  odometer, which decreases by ``r1 * heading`` along the ideal arc 1).

Obligations (each a :class:`verify.results.Result`, quantified over the domain
``d in [0.15 W, 0.40 W]``, ``p in [p_min, 2 L]`` that the start guard admits):

``geometry.tangent``
    the arcs turn the right way and the circles through ``I`` and ``F`` with the
    arcs' radii are tangent: ``|O_I O_F| = r1 + r2`` (then the S ends at ``F``
    with heading 0).
``geometry.switch``
    the arc-1 exit guard first holds at the tangent heading ``gamma`` (the
    heading at ``M``), neither before nor after.
``geometry.steer-limit`` / ``geometry.steer-limit.converse``
    the start guard implies ``|steer| <= theta_max`` on both arcs, and the
    converse (a start the steering allows is not refused).
``geometry.clear.<obstacle>.arc<k>``
    the body swept along arc ``k`` does not overlap the front car, the rear car or
    the kerb (interiors; touching is not an overlap).
``geometry.clear.rear-car.at-F``
    the gap between the rear bumper and the rear car at ``F``.
``geometry.boundary``
    the feasibility boundary ``p*(d)`` against the paper's "from p_min + 110 mm".

Proofs are z3 (nonlinear real arithmetic) with the trig eliminated exactly
(:mod:`verify.geometry_z3`); every witness is replayed in plain floats with
:func:`rules.evaluate.compile_scalar` and :mod:`verify.geometry_plane`, and,
unless ``replay=False``, in the closed-loop simulator.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import z3

from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.model import State, Table, Transition
from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_GEOMETRY_RLIMIT
from baliza.verify.geometry import plane
from baliza.verify.geometry.exact import (
    Ang,
    Trans,
    Unsupported,
    rational,
    reciprocal_times,
    to_float,
)
from baliza.verify.results import Location, Result, Verdict
from baliza.verify.solver.encode import budget_solver, unknown_reason

#: Share of the budget given to each certificate before the direct clearance query.
CERTIFICATE_SHARE = 0.1

__all__ = [
    "Boundary",
    "GeometryConfig",
    "GeometryUnavailable",
    "feasibility_boundary",
    "geometry_results",
    "maneuver_at",
]

PAPER_MARGIN = 110.0  # [mm] section 5: "only from p = p_min + 110 mm it is possible to park"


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


# ----------------------------------------------------------------------------- spec


@dataclass(frozen=True)
class _Spec:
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


def _spec(table: Table, cfg: GeometryConfig) -> _Spec:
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
    path = _nominal_path(table, start.source)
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
    return _Spec(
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


def _nominal_path(table: Table, target: str) -> tuple[Transition, ...] | None:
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


def _gap_index(sp: _Spec) -> int | None:
    """Index in the nominal path of the last transition assigning the gap register."""
    idx = None
    for i, t in enumerate(sp.path):
        if any(a.register == sp.gap for a in t.assignments):
            idx = i
    return idx


def _odometer_on_path(sp: _Spec, i: int, p: Any) -> Any:
    """Ideal odometer at the i-th transition of the nominal path: the reference's x in the
    frame of Eq. 5 plus p + L (0 where the gap begins, p where it ends, p + L at I)."""
    g = _gap_index(sp)
    if g is None or i > g:
        return p + sp.L
    return p if i == g else p * 0


def _readings(sp: _Spec, d: Any) -> dict[str, Any]:
    """Ideal readings along steps 1 and 2: SR1/SF1 look right at the parked row's left side
    (docs/conventions.md), heading 0 (the odometer is :func:`_odometer_on_path`)."""
    return {"SR1": sp.W / 2 + d, "SF1": sp.W / 2 + d, "heading": 0.0}


# ----------------------------------------------------------------------------- floats


@dataclass(frozen=True)
class _Q:
    """Plain-float quantities at one (d, p)."""

    d: float
    p: float
    registers: dict[str, float]
    admitted: bool
    steer1: float
    steer2: float
    r1: float
    r2: float
    gamma: float
    switch: float | None
    error: str | None = None
    length: float = math.nan  # planned length q of the S: F = (-q, -(W + d)) [mm]

    @property
    def R_eq5(self) -> float:  # noqa: N802 - the paper's symbol
        h = self.registers.get("_h", math.nan)
        q = self.length if math.isfinite(self.length) else self.p
        return (h * h + q**2) / (4 * h)

    def layout(self, sp: _Spec) -> plane.Layout:
        return plane.Layout(sp.W, sp.L, sp.b, self.d, self.p, sp.cfg.kerb_gap, sp.x_front)

    def path(self) -> plane.Path:
        return plane.Path(self.r1, self.r2, self.gamma, self.length)

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "d": self.d,
            "p": self.p,
            "R": self.registers.get("R", math.nan),
            "R_eq5": self.R_eq5,
            "admitted": self.admitted,
            "steer1_deg": math.degrees(self.steer1),
            "steer2_deg": math.degrees(self.steer2),
            "r1": self.r1,
            "r2": self.r2,
            "q": self.length,
            "gamma_deg": math.degrees(self.gamma),
            "switch_deg": None if self.switch is None else math.degrees(self.switch),
        }
        if self.error:
            out["error"] = self.error
        return out


class _Floats:
    """The table's expressions compiled once for plain floats."""

    def __init__(self, sp: _Spec) -> None:
        self.sp = sp
        t = sp.table
        self.consts = dict(t.constants)
        self.inputs = {i.name for i in t.inputs}
        self.path = [[(a.register, compile_scalar(a.expr)) for a in t.assignments]
                     for t in sp.path]
        self.start = compile_scalar(sp.start.guard)
        self.earlier = [compile_scalar(x.guard) for x in sp.earlier]
        self.steer1 = compile_scalar(sp.arc1.outputs["steer"])
        self.steer2 = compile_scalar(sp.arc2.outputs["steer"])
        self.exits = [compile_scalar(x.guard) for x in sp.exits]
        self.stops = [(x, compile_scalar(x.guard)) for x in sp.stops]

    def env(self, d: float, p: float) -> dict[str, float]:
        """Constants, registers at I (the nominal path's assignments run in order on the
        ideal readings) and the ideal readings at I."""
        sp = self.sp
        env: dict[str, float] = dict(self.consts)
        env.update(sp.table.initial_registers)
        env.update({i: math.nan for i in self.inputs})
        env.update(_readings(sp, d))
        env[sp.gap] = p
        for i, assigns in enumerate(self.path):
            env["odometer"] = float(_odometer_on_path(sp, i, p))
            for reg, f in assigns:
                env[reg] = float(f(env))
            if any(reg == sp.gap for reg, _ in assigns):
                env[sp.gap] = p  # the measured gap is the true gap, whatever the odometer model
        env["odometer"] = float(_odometer_on_path(sp, len(self.path), p))
        return env

    def at(self, d: float, p: float, *, with_switch: bool = True) -> _Q:
        sp = self.sp
        h = sp.W + d
        try:
            env = self.env(d, p)
            admitted = bool(self.start(env)) and not any(bool(g(env)) for g in self.earlier)
            s1, s2 = float(self.steer1(env)), float(self.steer2(env))
        except (EvalError, ArithmeticError, ValueError) as exc:
            regs = {"_h": h}
            return _Q(d, p, regs, False, math.nan, math.nan, math.nan, math.nan, math.nan,
                      None, f"{type(exc).__name__}: {exc}")
        t1, t2 = math.tan(s1), math.tan(s2)
        r1 = sp.l / -t1 if t1 < 0 else math.inf
        r2 = sp.l / t2 if t2 > 0 else math.inf
        q = float(env[sp.planned])
        gamma = math.atan2(q, r1 + r2 - h) if math.isfinite(r1 + r2) else math.nan
        regs = {r.name: float(env[r.name]) for r in sp.table.registers}
        regs["_h"] = h
        regs["_odometer_I"] = env["odometer"]
        sw = self.switch(env, r1) if with_switch else None
        return _Q(d, p, regs, admitted, s1, s2, r1, r2, gamma, sw, length=q)

    def exit_true(self, env: Mapping[str, float], heading: float, r1: float) -> bool:
        """Whether an arc-1 exit guard holds at ``heading`` on the ideal arc 1 (the odometer
        has decreased by the arc length r1 * heading since I)."""
        e = dict(env)
        e["heading"] = heading
        e["odometer"] = env["odometer"] - r1 * heading
        try:
            return any(bool(g(e)) for g in self.exits)
        except (EvalError, ArithmeticError, ValueError):
            return False

    def stop_true(self, env: Mapping[str, float], heading: float, q: _Q,
                  inputs: frozenset[str] = frozenset({"heading", "odometer"})) -> bool:
        """Whether an arc-2 exit guard reading only ``inputs`` holds at ``heading`` on the
        ideal arc 2 (extended past F to negative headings)."""
        e = dict(env)
        e["heading"] = heading
        e["odometer"] = env["odometer"] - q.r1 * q.gamma - q.r2 * (q.gamma - heading)
        for t, g in self.stops:
            if not t.guard.names() & self.inputs <= inputs:
                continue
            try:
                if bool(g(e)):
                    return True
            except (EvalError, ArithmeticError, ValueError):
                continue
        return False

    def switch(self, env: Mapping[str, float], r1: float) -> float | None:
        """Heading [rad] in [0, pi/2] where the arc-1 exit guard first holds (scan, bisection)."""
        if not self.exits:
            return None
        n = 400
        prev = 0.0
        if self.exit_true(env, 0.0, r1):
            return 0.0
        for i in range(1, n + 1):
            a = (math.pi / 2) * i / n
            if self.exit_true(env, a, r1):
                lo, hi = prev, a
                for _ in range(60):
                    mid = (lo + hi) / 2
                    if self.exit_true(env, mid, r1):
                        hi = mid
                    else:
                        lo = mid
                return hi
            prev = a
        return None

    def clear(self, q: _Q) -> tuple[bool, dict[str, Any]]:
        """Whether the swept body clears everything along both arcs (exact; touching allowed)."""
        sp = self.sp
        if not (math.isfinite(q.r1) and math.isfinite(q.r2) and math.isfinite(q.gamma)):
            return False, {"error": "the arcs are not defined (zero or wrong-signed steering)"}
        if not 0 <= q.gamma <= math.pi / 2:
            return False, {"error": f"tangent heading {math.degrees(q.gamma):.2f} deg "
                                    "outside [0, 90]"}
        lay, path = q.layout(sp), q.path()
        margins = plane.closed_form(lay, path)
        info: dict[str, Any] = {}
        ok = True
        for key, m in margins.items():
            obstacle, arc = key.rsplit(".arc", 1)
            hit: bool
            if m.value > 1e-9:
                hit = False
            elif m.exact and m.value >= -1e-9:
                hit = False  # touching
            elif m.exact:
                hit = True
            else:
                hit = plane.sweep(lay, path, int(arc), obstacle).overlap
            info[key] = {"margin": m.value, "exact": m.exact, "overlap": hit}
            ok = ok and not hit
        return ok, info


# ----------------------------------------------------------------------------- z3


@dataclass
class _Sym:
    """One z3 context: the domain, the latch, the start guard, the arcs' tangents."""

    sp: _Spec
    tr: Trans
    d: z3.ArithRef
    p: z3.ArithRef
    env: dict[str, Any]
    admitted: z3.BoolRef
    t1: z3.ArithRef
    t2: z3.ArithRef
    r1: z3.ArithRef
    r2: z3.ArithRef
    q: z3.ArithRef  # planned length of the S: F = (-q, -(W + d))
    odo_I: z3.ArithRef  # noqa: N815 - ideal odometer at I
    domain: list[z3.BoolRef] = field(default_factory=list)

    @property
    def h(self) -> z3.ArithRef:
        return rational(self.sp.W) + self.d


def _sym(sp: _Spec, prefix: str) -> _Sym:
    t = sp.table
    tr = Trans(t.constants, prefix)
    d, p = z3.Real(f"{prefix}.d"), z3.Real(f"{prefix}.p")
    domain = [d >= rational(sp.d_lo), d <= rational(sp.d_hi),
              p >= rational(sp.p_lo), p <= rational(sp.p_hi)]
    # One variable per register within its declared range. They occur in no other
    # constraint (the registers at I are computed below), so they change no verdict; they
    # are kept because nlsat's variable order, and with it the time a certificate takes
    # (0.01 s vs 14 s for the paper's rear car on arc 1), depends on them.
    for r in t.registers:
        v = tr.fresh(f"reg.{r.name}")
        if r.lo is not None:
            tr.add(v >= rational(r.lo))
        if r.hi is not None:
            tr.add(v <= rational(r.hi))
    env: dict[str, Any] = {r.name: rational(r.init) for r in t.registers}
    env[sp.gap] = p
    w = rational(sp.W / 2)
    ideal = {"SR1": w + d, "SF1": w + d, "heading": Ang(z3.RealVal(0), z3.RealVal(1))}
    for i in t.inputs:
        if i.name in ideal:
            env[i.name] = ideal[i.name]
    for k, tn in enumerate(sp.path):
        env["odometer"] = z3.simplify(_odometer_on_path(sp, k, p))
        last = k == len(sp.path) - 1
        for a in tn.assignments:
            if a.register == sp.gap:
                env[sp.gap] = p  # the measured gap is the true gap (set right after)
                continue
            val = tr.num(a.expr, env)
            if not isinstance(val, Ang):
                if not z3.is_rational_value(z3.simplify(val)):
                    val = tr.define(f"latch.{a.register}" if last else f"{tn.id}.{a.register}",
                                    val)
            env[a.register] = val
    odo_I = z3.simplify(_odometer_on_path(sp, len(sp.path), p))  # noqa: N806
    # inputs are not readable after the latch unless the caller binds them again
    after = {k: v for k, v in env.items() if k not in {i.name for i in t.inputs}}
    admitted = z3.And(tr.bool(sp.start.guard, after),
                      *[z3.Not(tr.bool(x.guard, after)) for x in sp.earlier])
    t1 = tr.tan_of(sp.arc1.outputs["steer"], after)
    t2 = tr.tan_of(sp.arc2.outputs["steer"], after)
    l_ = rational(sp.l)
    r1 = z3.simplify(reciprocal_times(l_, -t1))
    r2 = z3.simplify(reciprocal_times(l_, t2))
    q = after[sp.planned]
    if isinstance(q, Ang):
        raise Unsupported(f"the planned length '{sp.planned}' is an angle")
    return _Sym(sp, tr, d, p, after, admitted, t1, t2, r1, r2, q, odo_I, domain)


@dataclass(frozen=True)
class _Outcome:
    verdict: Verdict
    model: dict[str, float] | None
    reason: str
    seconds: float


@dataclass(frozen=True)
class Budget:
    """Budget of one geometry query: ``rlimit`` z3 resource units (deterministic),
    ``timeout`` seconds of wall clock (backstop only; see :mod:`verify.z3terms`)."""

    rlimit: int = DEFAULT_GEOMETRY_RLIMIT
    timeout: float = DEFAULT_BACKSTOP

    def share(self, fraction: float) -> Budget:
        """A smaller budget for a cheap first attempt (e.g. a certificate before the
        direct query); still deterministic."""
        return Budget(max(1, int(self.rlimit * fraction)) if self.rlimit > 0 else 0,
                      self.timeout)


def _check(constraints: Sequence[z3.BoolRef], budget: Budget,
           watch: Mapping[str, z3.ArithRef]) -> _Outcome:
    t0 = time.perf_counter()
    s = budget_solver(budget.rlimit, budget.timeout)
    s.add(*constraints)
    r = s.check()
    dt = time.perf_counter() - t0
    if r == z3.unsat:
        return _Outcome(Verdict.PROVED, None, "z3: the negation is unsatisfiable", dt)
    if r == z3.sat:
        m = s.model()
        vals: dict[str, float] = {}
        for k, term in watch.items():
            try:
                vals[k] = to_float(m.eval(term, model_completion=True))
            except ValueError:
                continue
        return _Outcome(Verdict.VIOLATED, vals, "z3 found values", dt)
    return _Outcome(Verdict.UNKNOWN, None,
                    unknown_reason(s.reason_unknown(), budget.rlimit, budget.timeout, dt), dt)


def _validity(sym: _Sym, extra: Sequence[z3.BoolRef], budget: Budget) -> str | None:
    """None if every translated operation is defined (and exact) on the domain, else why not."""
    base = [*sym.domain, *sym.tr.side_weak, *extra]
    for what, cond in sym.tr.valid:
        out = _check([*base, z3.Not(cond)], budget, {"d": sym.d, "p": sym.p})
        if out.verdict is Verdict.VIOLATED:
            m = out.model or {}
            return f"{what} (e.g. at d={m.get('d', math.nan):.6g}, p={m.get('p', math.nan):.6g})"
        if out.verdict is Verdict.UNKNOWN:
            return f"could not show that the translation is exact: {what} ({out.reason})"
    return None


# ----------------------------------------------------------------------------- results


def _loc(loc: Any) -> Location:
    return Location.of(loc)


class _Run:
    def __init__(self, sp: _Spec, budget: Budget, replay: bool) -> None:
        self.sp = sp
        self.budget = budget
        self.replay = replay
        self.fl = _Floats(sp)
        self.eps = sp.cfg.rel_tol
        self.tan_max = math.tan(sp.theta_max)
        self.tangent_proved = False

    # -- witnesses ---------------------------------------------------------------

    def probe(self, d: float, p: float, confirm: Callable[[_Q], bool],
              with_switch: bool = False) -> _Q | None:
        """The witness itself or a nearby point in the domain that the float replay confirms."""
        sp = self.sp
        cands = [(d, p)]
        for step in (1e-9, 1e-6, 1e-3, 0.1, 1.0, 5.0):
            for sd in (0, 1, -1):
                for sq in (0, 1, -1):
                    if sd or sq:
                        cands.append((d + sd * step, p + sq * step))
        for dd, pp in cands:
            dd = min(max(dd, sp.d_lo), sp.d_hi)
            pp = min(max(pp, sp.p_lo), sp.p_hi)
            q = self.fl.at(dd, pp, with_switch=with_switch)
            if q.error is None and confirm(q):
                return q
        return None

    def simulate(self, d: float, p: float) -> dict[str, Any]:
        return _simulate(self.sp, d, p) if self.replay else {"outcome": "skipped (replay=False)"}

    def result(self, rid: str, loc: Location | None, out: _Outcome, *, proved_msg: str,
               violated_msg: Callable[[_Q], str], confirm: Callable[[_Q], bool],
               extra: Mapping[str, Any] | None = None, severity: str = "error",
               reason: str | None = None, predicted: str = "") -> Result:
        details: dict[str, Any] = {"solver": out.reason, **(extra or {})}
        if reason is not None:
            return Result(rid, _kind(rid), Verdict.UNKNOWN, loc,
                          f"the translation is not exact here: {reason}", severity=severity,
                          seconds=out.seconds, details=details)
        kind = _kind(rid)
        if out.verdict is Verdict.PROVED:
            return Result(rid, kind, Verdict.PROVED, loc, proved_msg, severity=severity,
                          seconds=out.seconds, details=details)
        if out.verdict is Verdict.UNKNOWN:
            return Result(rid, kind, Verdict.UNKNOWN, loc,
                          f"not decided: {out.reason}", severity=severity, seconds=out.seconds,
                          details=details)
        m = out.model or {}
        q = self.probe(m.get("d", math.nan), m.get("p", math.nan), confirm,
                       with_switch=rid == "geometry.switch")
        if q is None:
            return Result(rid, kind, Verdict.UNKNOWN, loc,
                          "z3 found a witness, but the plain-float replay does not confirm it "
                          f"(z3 values {m})", severity=severity, seconds=out.seconds,
                          details=details)
        witness = {**q.summary(), "z3": m}
        details["geometry_says"] = predicted
        details["simulated"] = self.simulate(q.d, q.p)
        return Result(rid, kind, Verdict.VIOLATED, loc, violated_msg(q), witness=witness,
                      severity=severity, seconds=out.seconds, details=details)

    # -- obligations -------------------------------------------------------------

    def tangent(self) -> Result:
        sp = self.sp
        rid = "geometry.tangent"
        loc = _loc(sp.arc1.output_locs.get("steer", sp.arc1.loc))
        try:
            sy = _sym(sp, "tan")
        except Unsupported as exc:
            return _unknown(rid, loc, str(exc))
        h, q, r1, r2 = sy.h, sy.q, sy.r1, sy.r2
        D2 = q * q + (r1 + r2 - h) ** 2  # noqa: N806
        S2 = (r1 + r2) ** 2  # noqa: N806
        eps = rational(self.eps)
        bad = z3.Or(sy.t1 >= 0, sy.t2 <= 0, D2 - S2 > eps * S2, S2 - D2 > eps * S2)
        why = _validity(sy, [sy.admitted], self.budget)
        out = _check([*sy.domain, *sy.tr.side, sy.admitted, bad], self.budget,
                     {"d": sy.d, "p": sy.p})

        def err(q: _Q) -> float:
            h_ = sp.W + q.d
            s = q.r1 + q.r2
            return abs(q.length**2 + (s - h_) ** 2 - s * s) / (s * s)

        def confirm(q: _Q) -> bool:
            return q.admitted and (not (q.steer1 < 0 < q.steer2) or err(q) > self.eps)

        def vmsg(q: _Q) -> str:
            if not q.steer1 < 0 < q.steer2:
                return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm the arcs do not turn right then left "
                        f"(steer {math.degrees(q.steer1):.2f} deg, "
                        f"{math.degrees(q.steer2):.2f} deg)")
            h_ = sp.W + q.d
            dist = math.hypot(q.length, q.r1 + q.r2 - h_)
            return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm the arcs' circles are not tangent: "
                    f"|O_I O_F| = {dist:.2f} mm but r1 + r2 = {q.r1 + q.r2:.2f} mm "
                    f"(r1 = {q.r1:.2f}, r2 = {q.r2:.2f}, Eq. 5 R = {q.R_eq5:.2f}, planned length "
                    f"q = {q.length:.2f}); the S does not end at F = (-q, -(W+d)) with heading 0")

        res = self.result(
            rid, loc, out,
            proved_msg=("for every admitted (d, p) arc 1 turns right and arc 2 left, and their "
                        "circles (through I and through F) are tangent: |O_I O_F| = r1 + r2, so "
                        f"the S ends at F = (-{sp.planned}, -(W+d)) with heading 0"),
            violated_msg=vmsg, confirm=confirm, reason=why,
            extra={"r1": str(r1), "r2": str(r2), "rel_tol": self.eps,
                   "path": [x.id for x in sp.path], "planned": sp.planned,
                   "arcs": [sp.arc1.name, sp.arc2.name]},
            predicted="the S-path misses F",
        )
        self.tangent_proved = res.verdict is Verdict.PROVED
        return res

    def switch(self) -> Result:
        sp = self.sp
        rid = "geometry.switch"
        if not sp.exits:
            return _unknown(rid, _loc(sp.arc1.loc),
                            f"no transition leads from {sp.arc1.name} to {sp.arc2.name}")
        loc = _loc(sp.exits[0].guard_loc)
        try:
            sy = _sym(sp, "sw")
            hd = sy.tr.angle_var("sw.heading")
            s, c = hd.s, hd.c
            env = dict(sy.env)
            env["heading"] = Ang(s, c)  # the radian only where the guard needs it
            if any("odometer" in x.guard.names() for x in sp.exits):
                # ideal odometer on arc 1: it decreases by the arc length r1 * heading
                assert hd.rad is not None
                env["odometer"] = sy.odo_I - sy.r1 * hd.rad
                env["heading"] = hd
            ex = z3.Or(*[sy.tr.bool(x.guard, env) for x in sp.exits])
        except Unsupported as exc:
            return _unknown(rid, loc, str(exc))
        h, q, r1, r2 = sy.h, sy.q, sy.r1, sy.r2
        D = sy.tr.fresh("dist")  # noqa: N806
        sy.tr.add(z3.And(D >= 0, D * D == q * q + (r1 + r2 - h) ** 2))
        unit = [s >= 0]
        eps = rational(self.eps)
        base = [*sy.domain, *sy.tr.side, sy.admitted, *unit, r1 + r2 - h > 0]
        why = _validity(sy, [sy.admitted, *unit], self.budget)
        watch = {"d": sy.d, "p": sy.p, "sin_heading": s}
        early = _check([*base, s * D <= q * (1 - eps), ex], self.budget, watch)
        late = _check([*base, s * D >= q * (1 + eps), z3.Not(ex)], self.budget, watch)
        out = early if early.verdict is not Verdict.PROVED else late
        which = "early" if out is early else "late"
        out = replace(out, seconds=early.seconds + late.seconds)

        def confirm(q: _Q) -> bool:
            if not q.admitted or not math.isfinite(q.gamma):
                return False
            if q.switch is None:
                return which == "late"
            tol = 1e-7
            return q.switch < q.gamma - tol if which == "early" else q.switch > q.gamma + tol

        def vmsg(q: _Q) -> str:
            sw = ("never (within 90 deg)" if q.switch is None
                  else f"{math.degrees(q.switch):.3f} deg")
            word = "before" if which == "early" else "after"
            return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm arc 1 ends {word} M: the exit guard first "
                    f"holds at heading {sw}, the arcs are tangent at "
                    f"{math.degrees(q.gamma):.3f} deg")

        return self.result(
            rid, loc, out,
            proved_msg=("for every admitted (d, p) the arc-1 exit guard first holds exactly at the "
                        f"tangent heading gamma (sin gamma = {sp.planned} / |O_I O_F|), i.e. at M"
                        + (" (the odometer on the ideal arc 1: odometer(I) - r1 * heading)"
                           if any("odometer" in x.guard.names() for x in sp.exits) else "")),
            violated_msg=vmsg, confirm=confirm, reason=why,
            extra={"early": early.reason, "late": late.reason, "rel_tol": self.eps,
                   "exits": [x.id for x in sp.exits]},
            predicted="arc 1 switches off M",
        )

    def steer_limit(self) -> list[Result]:
        sp = self.sp
        loc = _loc(sp.start.guard_loc)
        rid, rid2 = "geometry.steer-limit", "geometry.steer-limit.converse"
        try:
            sy = _sym(sp, "st")
        except Unsupported as exc:
            return [_unknown(rid, loc, str(exc)), _unknown(rid2, loc, str(exc), "warning")]
        T = rational(self.tan_max)  # noqa: N806
        eps = rational(self.eps)
        a1 = z3.If(sy.t1 >= 0, sy.t1, -sy.t1)
        a2 = z3.If(sy.t2 >= 0, sy.t2, -sy.t2)
        extra = {"tan_theta_max": self.tan_max, "theta_max_deg": math.degrees(sp.theta_max),
                 "R_min": sp.l / self.tan_max, "rel_tol": self.eps,
                 "encoding": "|steer| <= theta_max <=> |tan steer| <= tan(theta_max) "
                             "(tan(theta_max) evaluated in floats)",
                 "guard": str(sp.start.guard)}
        watch = {"d": sy.d, "p": sy.p}
        why = _validity(sy, [], self.budget)
        out = _check([*sy.domain, *sy.tr.side, sy.admitted,
                      z3.Or(a1 > T * (1 + eps), a2 > T * (1 + eps))], self.budget, watch)

        def over(q: _Q) -> bool:
            return max(abs(q.steer1), abs(q.steer2)) > sp.theta_max

        r_a = self.result(
            rid, loc, out,
            proved_msg=(f"the start guard '{sp.start.guard}' implies that both arcs steer within "
                        f"+-{math.degrees(sp.theta_max):.3g} deg for every (d, p) in the domain"),
            violated_msg=lambda q: (
                f"the start guard admits d={q.d:.1f} mm, p={q.p:.1f} mm, where the arcs need "
                f"{max(abs(q.steer1), abs(q.steer2)) * 180 / math.pi:.3f} deg of steering "
                f"(limit {math.degrees(sp.theta_max):.3g} deg; arc radii {q.r1:.2f} and "
                f"{q.r2:.2f} mm, R_min = {sp.l / self.tan_max:.2f} mm)"),
            confirm=lambda q: q.admitted and over(q), extra=extra, reason=why,
            predicted="the arcs need more steering than the limit",
        )
        out2 = _check([*sy.domain, *sy.tr.side, z3.Not(sy.admitted),
                       a1 <= T * (1 - eps), a2 <= T * (1 - eps)], self.budget, watch)
        r_b = self.result(
            rid2, loc, out2,
            proved_msg=("conversely, every (d, p) whose arcs stay within the steering limit is "
                        "admitted by the start guard: the guard is exactly R >= R_min"),
            violated_msg=lambda q: (
                f"the start guard refuses d={q.d:.1f} mm, p={q.p:.1f} mm although the arcs need "
                f"only {max(abs(q.steer1), abs(q.steer2)) * 180 / math.pi:.3f} deg of steering"),
            confirm=lambda q: (not q.admitted) and not over(q), extra=extra, reason=why,
            severity="warning", predicted="a feasible start is refused",
        )
        return [r_a, r_b]

    def clearance(self, arc: int, obstacle: str) -> Result:
        sp = self.sp
        rid = f"geometry.clear.{obstacle}.arc{arc}"
        state = sp.arc1 if arc == 1 else sp.arc2
        loc = _loc(state.loc)
        try:
            sy = _sym(sp, f"cl{arc}{obstacle}")
        except Unsupported as exc:
            return _unknown(rid, loc, str(exc))
        W, L, b = rational(sp.W), rational(sp.L), rational(sp.b)  # noqa: N806
        w = W / 2
        h, p = sy.h, sy.p
        r = sy.r1 if arc == 1 else sy.r2
        s, c, u, v = (z3.Real(f"{rid}.{n}") for n in ("s", "c", "u", "v"))
        q = sy.q  # F = (-q, -h)
        if self.tangent_proved:
            sweep_end = s * (sy.r1 + sy.r2) <= q
        else:
            D = sy.tr.fresh("dist")  # noqa: N806
            sy.tr.add(z3.And(D >= 0, D * D == q * q + (sy.r1 + sy.r2 - h) ** 2))
            sweep_end = s * D <= q
        if arc == 1:
            ox, oy = z3.RealVal(0), -r
            xr, yr = -r * s, -r + r * c
            rho2 = u * u + (v + r) ** 2
        else:
            ox, oy = -q, -h + r
            xr, yr = -q + r * s, -h + r - r * c
            rho2 = u * u + (v - r) ** 2
        X = xr + u * c - v * s  # noqa: N806
        Y = yr + u * s + v * c  # noqa: N806
        xf = rational(sp.x_front)
        kerb_y = -h - w - rational(sp.cfg.kerb_gap)
        inside: list[z3.BoolRef]
        box_hints: list[z3.BoolRef] = []
        certs: list[tuple[str, z3.BoolRef, str]] = []
        sigma = 1 if arc == 1 else -1  # the centre is on the body's right (arc 1) / left (arc 2)
        r_out2 = rational(max(sp.b, sp.L - sp.b) ** 2) + (r + w) ** 2
        if obstacle == "kerb":
            inside = [Y < kerb_y]
        else:
            x0 = xf if obstacle == "front-car" else xf - p - L
            x1 = xf + L if obstacle == "front-car" else xf - p
            y0, y1 = -h - w, -h + w
            inside = [X > x0, X < x1, Y > y0, Y < y1]
            dx = z3.If(ox < x0, x0 - ox, z3.If(ox > x1, ox - x1, 0))
            dy = z3.If(oy < y0, y0 - oy, z3.If(oy > y1, oy - y1, 0))
            box_hints = [(X - ox) ** 2 >= dx * dx, (Y - oy) ** 2 >= dy * dy]  # implied (box)
            # certificate 1 (outer radial): every obstacle point is at least |dx, dy| from the
            # centre, every body point at most r_out from it
            certs.append(("outer radial separation", z3.Or(r <= 0, dx * dx + dy * dy <= r_out2),
                          "every point of the obstacle is farther from the arc's centre than "
                          "every point of the body"))
            # certificate 2 (inner radial): in the frame turning with the body, body points have
            # sigma * V > r - W/2 while obstacle points have sigma * V <= A sin + B cos <= |A, B|
            xs, ys = (x0, y1) if sigma == 1 else (x1, y0)
            ca, cb = -sigma * (xs - ox), sigma * (ys - oy)
            certs.append(("inner radial separation",
                          z3.Or(r <= w, ca * ca + cb * cb >= (r - w) ** 2),
                          "the obstacle's corner nearest the centre never reaches the body's "
                          "inner side, r - W/2 from the centre"))
        # implied by the body parametrisation (docs/geometry.md, "hints")
        hints = [(X - ox) ** 2 + (Y - oy) ** 2 == rho2, rho2 <= r_out2]
        on_arc = [s * s + c * c == 1, s >= 0, c >= 0, sweep_end, r > 0]
        body = [*on_arc, u > -b, u < L - b, v > -w, v < w]
        # certificate 3 (extreme corner): for heading in [0, 90 deg] the body's extreme points
        # are corners: min x = x_ref - b cos - W/2 sin, min y = y_ref - b sin - W/2 cos, ...
        lb = rational(sp.L - sp.b)
        ext = {"min_x": xr - b * c - w * s, "max_x": xr + lb * c + w * s,
               "min_y": yr - b * s - w * c, "max_y": yr + lb * s + w * c}
        if obstacle == "kerb":
            if arc == 1 and self.tangent_proved:
                # on arc 1 the lowest corner's y, -r + (r - W/2) cos a - b sin a, decreases with a
                # (r >= W/2): its minimum is at the switch heading gamma
                sg, cg = q / (sy.r1 + sy.r2), (sy.r1 + sy.r2 - h) / (sy.r1 + sy.r2)
                certs.append(("lowest corner at M",
                              z3.Or(r < w, -r + (r - w) * cg - b * sg < kerb_y),
                              "the body's lowest corner descends monotonically along arc 1 and "
                              "is still above the kerb at M"))
            certs.append(("lowest corner", z3.And(*on_arc, ext["min_y"] < kerb_y),
                          "the body's lowest corner stays above the kerb along the whole arc"))
        else:
            for key, side, cond in (("min_x", "right of the obstacle", ext["min_x"] < x1),
                                    ("max_x", "left of the obstacle", ext["max_x"] > x0),
                                    ("min_y", "above the obstacle", ext["min_y"] < y1),
                                    ("max_y", "below the obstacle", ext["max_y"] > y0)):
                certs.append((f"separating line ({key})", z3.And(*on_arc, cond),
                              f"the body stays {side} along the whole arc"))
        why = _validity(sy, [sy.admitted], self.budget)
        method = "direct"
        out: _Outcome | None = None
        spent = 0.0
        for cname, fails, cwhy in certs:
            co = _check([*sy.domain, *sy.tr.side, sy.admitted, fails],
                        self.budget.share(CERTIFICATE_SHARE), {"d": sy.d, "p": sy.p})
            spent += co.seconds
            if co.verdict is Verdict.PROVED:
                out = replace(co, reason=f"z3: {cname} -- {cwhy}", seconds=spent)
                method = cname
                break
        watch = {"d": sy.d, "p": sy.p, "sin_heading": s, "u": u, "v": v}
        direct = [*sy.domain, *sy.tr.side, sy.admitted, *body, *inside]
        attempts = [("direct", []), ("direct with radial hints", hints)]
        if box_hints:
            attempts.append(("direct with radial and box hints", [*hints, *box_hints]))
        for aname, extra_hints in attempts:
            if out is not None and out.verdict is not Verdict.UNKNOWN:
                break
            o = _check([*direct, *extra_hints], self.budget, watch)
            spent += o.seconds
            out = replace(o, seconds=spent)
            method = aname
        assert out is not None
        fl = self.fl

        def confirm(q: _Q) -> bool:
            if not q.admitted:
                return False
            ok, info = fl.clear(q)
            key = f"{obstacle}.arc{arc}"
            return bool(info.get(key, {}).get("overlap", False)) or "error" in info

        name = obstacle.replace("-", " ")

        def vmsg(q: _Q) -> str:
            lay, path = q.layout(sp), q.path()
            sw = plane.sweep(lay, path, arc, obstacle)
            at = "" if sw.first_deg is None else f" from heading {sw.first_deg:.2f} deg"
            return (f"at d={q.d:.1f} mm, p={q.p:.1f} mm (admitted by the start guard) the body "
                    f"overlaps the {name} during arc {arc}{at} (overlap area up to "
                    f"{sw.area:.0f} mm^2)")

        margin_note = _margin_samples(self, arc, obstacle)
        return self.result(
            rid, loc, out,
            proved_msg=(f"for every admitted (d, p) the body swept along the ideal arc {arc} "
                        f"({state.name}) does not overlap the {name}"
                        + (" (touching allowed)" if margin_note.get("touches") else "")),
            violated_msg=vmsg, confirm=confirm, reason=why,
            extra={"method": method, "model": _MODEL_NOTE, **margin_note},
            predicted=f"collides with the {name} on arc {arc}",
        )

    def at_f(self) -> Result:
        sp = self.sp
        rid = "geometry.clear.rear-car.at-F"
        loc = _loc(sp.arc2.loc)
        try:
            sy = _sym(sp, "atF")
        except Unsupported as exc:
            return _unknown(rid, loc, str(exc), "warning")
        b, xf = rational(sp.b), rational(sp.x_front)
        gap = (-sy.q - b) - (xf - sy.p)  # F = (-q, -h); the rear car's front at x_front - p
        why = _validity(sy, [sy.admitted], self.budget)
        out = _check([*sy.domain, *sy.tr.side, sy.admitted, gap <= 0], self.budget,
                     {"d": sy.d, "p": sy.p})
        stop = _stop_samples(self)

        def gap_f(q: _Q) -> float:
            return (-q.length - sp.b) - (sp.x_front - q.p)

        samples = []
        for frac in (0.15, 0.40):
            dd = frac * sp.W
            ps = _first(_admits(self.fl, dd), sp.p_lo, sp.p_hi)
            if ps is not None:
                qq = self.fl.at(dd, ps, with_switch=False)
                samples.append({"d": dd, "p": ps, "q": qq.length, "gap_mm": gap_f(qq)})
        ex = (f" (e.g. {samples[0]['gap_mm']:.1f} mm at d={samples[0]['d']:.1f} mm, "
              f"p={samples[0]['p']:.1f} mm)") if samples else ""

        def vmsg(q: _Q) -> str:
            what = ("exactly the rear car's front bumper" if abs(gap_f(q)) < 1e-6
                    else f"beyond the rear car's front bumper at x = {sp.x_front - q.p:.1f} mm")
            return (f"at F (d={q.d:.1f} mm, p={q.p:.1f} mm, planned length "
                    f"{sp.planned} = {q.length:.1f} mm) the rear bumper is at "
                    f"x = {-q.length - sp.b:.1f} mm, {what} "
                    f"(gap {gap_f(q):.1f} mm): with the rear bumpers level at I "
                    "(docs/conventions.md) "
                    "the ideal S ends in contact with the rear car; the table's step-4 stop "
                    "ends arc 2 before F")

        return self.result(
            rid, loc, out,
            proved_msg=("at F = (-" + sp.planned + ", -(W+d)) the rear bumper keeps a positive gap "
                        f"{sp.gap} - {sp.planned} - b - x_front to the rear car for every admitted "
                        "(d, p)" + ex),
            violated_msg=vmsg, reason=why,
            confirm=lambda q: q.admitted and gap_f(q) <= 0, severity="warning",
            extra={"front_gap_at_F": "q - L + b + x_front", "kerb_gap_at_F": sp.cfg.kerb_gap,
                   "rear_gap_at_F": "p - q - b - x_front", "samples": samples,
                   "step4_stop": stop},
            predicted="touches the rear car at F",
        )


def _kind(rid: str) -> str:
    parts = rid.split(".")
    return ".".join(parts[:3]) if parts[1] == "clear" else ".".join(parts[:2])


def _unknown(rid: str, loc: Location | None, why: str, severity: str = "error") -> Result:
    return Result(rid, _kind(rid), Verdict.UNKNOWN, loc, f"the geometry cannot decide this: {why}",
                  severity=severity)


_MODEL_NOTE = (
    "ideal arcs: arc 1 about O_I = (0, -r1) from I (heading 0) to the tangent heading gamma, "
    "arc 2 about O_F = (-p, -(W+d) + r2) from gamma down to heading 0 at F; the table's step-4 "
    "stop (SR3 <= s) ends arc 2 at or before F, so the driven arc 2 is a part of the ideal one "
    "and its clearance follows; overshoot of the discrete controller and step 5 are not modelled"
)


def _admits(fl: _Floats, d: float) -> Callable[[float], bool]:
    def pred(p: float) -> bool:
        return fl.at(d, p, with_switch=False).admitted

    return pred


def _margin_samples(run: _Run, arc: int, obstacle: str) -> dict[str, Any]:
    """Closed-form margins at a few admitted sample points (documentation of the derivation)."""
    sp = run.sp
    rows = []
    touches = False
    for frac in (0.15, 0.25, 0.40):
        d = frac * sp.W
        ps = _first(_admits(run.fl, d), sp.p_lo, sp.p_hi)
        if ps is None:
            continue
        for p in (ps, sp.p_hi):
            q = run.fl.at(d, p, with_switch=False)
            if q.error or not math.isfinite(q.gamma):
                continue
            m = plane.closed_form(q.layout(sp), q.path())[f"{obstacle}.arc{arc}"]
            touches = touches or abs(m.value) < 1e-6
            rows.append({"d": d, "p": p, "margin_mm": m.value, "exact": m.exact})
    key = f"{obstacle}.arc{arc}"
    formula = ""
    if rows:
        q = run.fl.at(rows[0]["d"], rows[0]["p"], with_switch=False)
        formula = plane.closed_form(q.layout(sp), q.path())[key].formula
    return {"closed_form": formula, "margins": rows, "touches": touches}


def _stop_samples(run: _Run) -> list[dict[str, Any]]:
    """Where the table's arc-2 exit (e.g. SR3 <= s) fires on the ideal arc 2, in floats."""
    sp = run.sp
    out = []
    for frac in (0.15, 0.25, 0.40):
        d = frac * sp.W
        ps = _first(_admits(run.fl, d), sp.p_lo, sp.p_hi)
        if ps is None:
            continue
        q = run.fl.at(d, ps, with_switch=False)
        st = _step4_stop(run, q)
        if st is not None:
            out.append(st)
    return out


def _ray(lay: plane.Layout, x: float, y: float, dx: float, dy: float,
         rng: float = 4000.0) -> float:
    import shapely

    seg = shapely.LineString([(x, y), (x + dx * rng, y + dy * rng)])
    best = math.inf
    for name in plane.OBSTACLES:
        inter = seg.intersection(lay.polygon(name))
        if not inter.is_empty:
            best = min(best, shapely.Point(x, y).distance(inter))
    return best


def _step4_stop(run: _Run, q: _Q) -> dict[str, Any] | None:
    """Heading at which the arc-2 exit guard first holds (reading only SR3) on the ideal arc 2."""
    sp = run.sp
    guards = [t for t in sp.stops if t.guard.names() & {i.name for i in sp.table.inputs} <= {"SR3"}]
    if not guards or not math.isfinite(q.gamma):
        return None
    fs = [compile_scalar(t.guard) for t in guards]
    env = run.fl.env(q.d, q.p)
    lay, path = q.layout(sp), q.path()

    def fires(a: float) -> bool:
        x, y, ph = path.pose(2, a, lay)
        rb = (x - sp.b * math.cos(ph), y - sp.b * math.sin(ph))
        e = dict(env)
        e["SR3"] = _ray(lay, rb[0], rb[1], -math.cos(ph), -math.sin(ph))
        try:
            return any(bool(f(e)) for f in fs)
        except (EvalError, ArithmeticError, ValueError):
            return False

    n = 400
    prev = q.gamma
    if fires(prev):
        return {"d": q.d, "p": q.p, "stop_heading_deg": math.degrees(prev),
                "transition": guards[0].id}
    for i in range(1, n + 1):
        a = q.gamma * (1 - i / n)
        if fires(a):
            lo, hi = a, prev
            for _ in range(50):
                mid = (lo + hi) / 2
                if fires(mid):
                    lo = mid
                else:
                    hi = mid
            x, y, ph = path.pose(2, lo, lay)
            rear_gap = x - sp.b * math.cos(ph) - sp.W / 2 * math.sin(ph) - (sp.x_front - q.p)
            return {"d": q.d, "p": q.p, "transition": guards[0].id,
                    "stop_heading_deg": math.degrees(lo),
                    "rear_bumper_gap_mm": rear_gap,
                    "note": "the ideal arc 2 is cut here; step 5 then drives straight with this "
                            "heading (not modelled by the geometry)"}
        prev = a
    return None


# ----------------------------------------------------------------------------- boundary


def _first(pred: Callable[[float], bool], lo: float, hi: float, n: int = 48,
           tol: float = 1e-6) -> float | None:
    """Smallest x in [lo, hi] with pred(x) (grid then bisection); None if there is none."""
    xs = np.linspace(lo, hi, n + 1)
    vals = [pred(float(x)) for x in xs]
    if not any(vals):
        return None
    i = vals.index(True)
    if i == 0:
        return float(lo)
    a, b = float(xs[i - 1]), float(xs[i])
    while b - a > tol:
        mid = (a + b) / 2
        if pred(mid):
            b = mid
        else:
            a = mid
    return b


@dataclass(frozen=True)
class Boundary:
    """The feasibility boundary p*(d) of a table (arrays for a sweep plot) [mm].

    Attributes
    ----------
    d : ndarray
        Lateral gaps [mm].
    p_star : ndarray
        Smallest p at which the start guard admits the maneuver and the swept body
        clears everything along both arcs (NaN: none in the p range) [mm].
    p_guard : ndarray
        Smallest p the start guard admits [mm].
    p_clear : ndarray
        Smallest p at which the ideal arcs clear everything (guard ignored) [mm].
    p_min : float
        Eq. 1 [mm].
    binding : list of str
        Which condition sets p*: ``"start guard"``, ``"clearance"``, ``"both"``, ``"none"``.
    monotone : ndarray of bool
        Whether feasibility holds on the whole grid above p* (one interval).
    """

    d: np.ndarray
    p_star: np.ndarray
    p_guard: np.ndarray
    p_clear: np.ndarray
    p_min: float
    binding: list[str]
    monotone: np.ndarray

    @property
    def margin(self) -> np.ndarray:
        """``p*(d) - p_min`` [mm]."""
        return self.p_star - self.p_min


def feasibility_boundary(table: Table, d_values: Iterable[float], *,
                         config: GeometryConfig | None = None) -> Boundary:
    """The smallest feasible gap p*(d) for each lateral gap d, in plain floats.

    Feasible = the start guard admits (d, p) (evaluated on the table's own
    latch, in floats) and the body swept along both ideal arcs overlaps none of
    the front car, the rear car and the kerb (exact decision of
    :mod:`verify.geometry_plane`; touching allowed, as at F).

    Parameters
    ----------
    table : Table
    d_values : iterable of float
        Lateral gaps [mm].
    config : GeometryConfig, optional

    Returns
    -------
    Boundary
    """
    cfg = config or GeometryConfig()
    sp = _spec(table, cfg)
    fl = _Floats(sp)
    ds = np.asarray(list(d_values), dtype=float)
    out_s, out_g, out_c, mono, binding = [], [], [], [], []
    for d in ds:
        def adm(p: float, d: float = float(d)) -> bool:
            return fl.at(d, p, with_switch=False).admitted

        def clr(p: float, d: float = float(d)) -> bool:
            q = fl.at(d, p, with_switch=False)
            return q.error is None and fl.clear(q)[0]

        def feas(p: float, d: float = float(d)) -> bool:
            return adm(p, d) and clr(p, d)

        ps = _first(feas, sp.p_lo, sp.p_hi)
        pg = _first(adm, sp.p_lo, sp.p_hi)
        pc = _first(clr, sp.p_lo, sp.p_hi)
        out_s.append(math.nan if ps is None else ps)
        out_g.append(math.nan if pg is None else pg)
        out_c.append(math.nan if pc is None else pc)
        if ps is None:
            binding.append("none")
            mono.append(True)
            continue
        grid = np.linspace(ps, sp.p_hi, 25)
        mono.append(all(feas(float(x)) for x in grid))
        eg = pg is not None and abs(ps - pg) < 1e-3
        ec = pc is not None and abs(ps - pc) < 1e-3
        binding.append("both" if eg and ec else "start guard" if eg else "clearance" if ec
                       else "interplay")
    return Boundary(ds, np.array(out_s), np.array(out_g), np.array(out_c), sp.p_min, binding,
                    np.array(mono, dtype=bool))


def _boundary_result(run: _Run) -> Result:
    sp = run.sp
    t0 = time.perf_counter()
    fr = sp.cfg.boundary_d
    bd = feasibility_boundary(sp.table, [f * sp.W for f in fr], config=sp.cfg)
    rows: list[dict[str, Any]] = []
    for i, f in enumerate(fr):
        rows.append({
            "d_over_W": f, "d": float(bd.d[i]),
            "p_star": _nn(bd.p_star[i]), "p_star_minus_p_min": _nn(bd.margin[i]),
            "p_guard_minus_p_min": _nn(bd.p_guard[i] - sp.p_min),
            "p_clear_minus_p_min": _nn(bd.p_clear[i] - sp.p_min),
            "binding": bd.binding[i], "monotone": bool(bd.monotone[i]),
        })
    marg = bd.margin[np.isfinite(bd.margin)]
    details: dict[str, Any] = {"p_min": sp.p_min, "paper_margin_mm": PAPER_MARGIN, "rows": rows,
                               "p_range": [sp.p_lo, sp.p_hi]}
    if marg.size:
        inc = bool(np.all(np.diff(bd.p_star[np.isfinite(bd.p_star)]) >= -1e-6))
        mid = rows[fr.index(0.25)] if 0.25 in fr else rows[len(rows) // 2]
        details.update({"margin_min": float(marg.min()), "margin_max": float(marg.max()),
                        "increasing_in_d": inc})
        msg = (f"p*(d) - p_min ranges from {marg.min():.1f} mm to {marg.max():.1f} mm over "
               f"d = {fr[0]:.2f} W .. {fr[-1]:.2f} W ("
               + ", ".join(f"{r['d_over_W']:.2f} W: {_fmt(r['p_star_minus_p_min'])}" for r in rows)
               + f"); the paper reports parking only from p_min + {PAPER_MARGIN:.0f} mm; at "
               f"d = {mid['d_over_W']:.2f} W the boundary is p_min + "
               f"{_fmt(mid['p_star_minus_p_min'])} mm; "
               + ("bigger d needs bigger p (Fig. 9 trend)" if inc else
                  "p* does not grow with d (unlike Fig. 9)")
               + "; set by: " + ", ".join(sorted(set(bd.binding))))
    else:
        msg = "no (d, p) in the domain is feasible"
    if run.replay:
        details["replay"] = _boundary_replay(run, bd)
    return Result("geometry.boundary", "geometry.boundary", Verdict.PROVED,
                  _loc(sp.start.guard_loc), msg, severity="info",
                  seconds=time.perf_counter() - t0, details=details)


def _nn(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _fmt(x: float | None) -> str:
    return "none" if x is None else f"{x:.1f}"


def _boundary_replay(run: _Run, bd: Boundary) -> list[dict[str, Any]]:
    sp = run.sp
    rows = []
    picks = [0, len(bd.d) // 2, len(bd.d) - 1] if len(bd.d) > 2 else list(range(len(bd.d)))
    for i in sorted(set(picks)):
        ps = bd.p_star[i]
        if not math.isfinite(ps):
            continue
        for off in sp.cfg.replay_offsets:
            p = float(min(max(ps + off, sp.p_lo), sp.p_hi))
            d = float(bd.d[i])
            q = run.fl.at(d, p, with_switch=False)
            ok, _ = run.fl.clear(q) if q.error is None else (False, {})
            says = ("refused by the start guard" if not q.admitted
                    else "clears" if ok else "collides")
            rows.append({"d": d, "p": p, "p_minus_p_star": p - ps, "geometry": says,
                         "simulated": _simulate(sp, d, p)})
    return rows


# ----------------------------------------------------------------------------- simulator


def _simulate(sp: _Spec, d: float, p: float) -> dict[str, Any]:
    """One noise-free closed-loop run of the table on the paper's world."""
    try:
        from baliza.fsm.engine import TableController
        from baliza.sim import VehicleParams, World, run
    except ImportError as exc:  # pragma: no cover - the simulator is part of the package
        return {"outcome": "unavailable", "reason": str(exc)}
    k = sp.table.constants
    try:
        kw: dict[str, float] = {n: float(k[n]) for n in ("W", "L", "l", "b", "theta_max")}
        if "v_max" in k:
            kw["v_max"] = float(k["v_max"])
        veh = VehicleParams(**kw)
        world = World.paper(d, p, vehicle=veh, kerb_gap=sp.cfg.kerb_gap)
        out = run(TableController(sp.table, record=False), world, noise=False, record=False)
    except Exception as exc:  # noqa: BLE001 - report, do not crash the verdicts
        return {"outcome": "error", "reason": f"{type(exc).__name__}: {exc}"}
    j = out.to_json()
    return {
        "outcome": j["outcome"],
        "collision_with": None if out.collision is None else out.collision.obstacle,
        "collision_state": None if out.collision is None else out.collision.state,
        "min_clearance": j["min_clearance_mm"],
        "states": j["states"],
        "final": j["final"],
    }


# ----------------------------------------------------------------------------- entry


def maneuver_at(table: Table, d: float, p: float, *,
                config: GeometryConfig | None = None) -> dict[str, Any]:
    """The table's maneuver at one (d, p), in plain floats (the replay arithmetic).

    Parameters
    ----------
    table : Table
    d, p : float
        Lateral gap and gap length [mm].
    config : GeometryConfig, optional

    Returns
    -------
    dict
        ``R`` (the latched register), ``R_eq5`` (Eq. 5), ``R_min``, ``p_min`` [mm],
        ``admitted`` (start guard), ``steer1_deg``/``steer2_deg``, arc radii
        ``r1``/``r2`` [mm], ``gamma_deg`` (tangent heading at M), ``switch_deg``
        (where the arc-1 exit guard first holds), ``clear`` (no overlap along
        either arc) and ``margins`` (closed-form clearances [mm]).
    """
    sp = _spec(table, config or GeometryConfig())
    fl = _Floats(sp)
    q = fl.at(d, p)
    out = q.summary()
    out["R_min"] = sp.l / math.tan(sp.theta_max)
    out["p_min"] = sp.p_min
    if q.error is None and math.isfinite(q.gamma):
        ok, info = fl.clear(q)
        out["clear"] = ok
        out["margins"] = {k: v["margin"] for k, v in info.items() if isinstance(v, dict)}
    else:
        out["clear"] = False
        out["margins"] = {}
    return out



def geometry_results(table: Table, *, replay: bool = True,
                     timeout_s: float = DEFAULT_BACKSTOP,
                     rlimit: int = DEFAULT_GEOMETRY_RLIMIT,
                     config: GeometryConfig | None = None) -> list[Result]:
    """All geometry obligations of ``table`` (see the module docstring).

    Parameters
    ----------
    table : Table
        A loaded table with a ``maneuver`` section.
    replay : bool
        Also run every witness and a few points around the boundary in the
        closed-loop simulator (noise off); ``False`` is the fast path.
    timeout_s : float
        Wall-clock backstop per z3 query [s] (an answer cut by it is ``unknown``,
        flagged machine-dependent).
    rlimit : int
        Deterministic budget per z3 query, in z3 resource units (the budget that
        decides verdicts; 0 = unlimited). A certificate attempt before a direct
        clearance query gets a fixed share of it.
    config : GeometryConfig, optional
        Domain and layout.

    Returns
    -------
    list of Result
        Ids ``geometry.tangent``, ``geometry.switch``, ``geometry.steer-limit``,
        ``geometry.steer-limit.converse``, ``geometry.clear.<obstacle>.arc<k>``,
        ``geometry.clear.rear-car.at-F``, ``geometry.boundary``; a single
        ``geometry.maneuver`` unknown result when the table has no maneuver roles.
    """
    cfg = config or GeometryConfig()
    t0 = time.perf_counter()
    try:
        sp = _spec(table, cfg)
    except (GeometryUnavailable, KeyError) as exc:
        loc = Location.of(table.loc)
        return [Result("geometry.maneuver", "geometry.maneuver", Verdict.UNKNOWN, loc,
                       f"geometry not checked: {exc}", severity="info",
                       seconds=time.perf_counter() - t0)]
    r = _Run(sp, Budget(rlimit, timeout_s), replay)
    out: list[Result] = [r.tangent(), r.switch(), *r.steer_limit()]
    for arc in plane.ARCS:
        for obstacle in plane.OBSTACLES:
            out.append(r.clearance(arc, obstacle))
    out.append(r.at_f())
    out.append(_boundary_result(r))
    return out
