"""The geometry in plain floats: the table's expressions compiled once and evaluated at
one ``(d, p)`` (:class:`Floats`, :class:`Quantities`), the exact float clearance of
:mod:`verify.geometry.plane`, and the grid-then-bisection search :func:`first`.

This is the replay arithmetic: every z3 witness is confirmed here before it is reported.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.verify.geometry import plane
from baliza.verify.geometry.spec import Spec, odometer_on_path, readings


@dataclass(frozen=True)
class Quantities:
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

    def layout(self, sp: Spec) -> plane.Layout:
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


class Floats:
    """The table's expressions compiled once for plain floats."""

    def __init__(self, sp: Spec) -> None:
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
        env.update(readings(sp, d))
        env[sp.gap] = p
        for i, assigns in enumerate(self.path):
            env["odometer"] = float(odometer_on_path(sp, i, p))
            for reg, f in assigns:
                env[reg] = float(f(env))
            if any(reg == sp.gap for reg, _ in assigns):
                env[sp.gap] = p  # the measured gap is the true gap, whatever the odometer model
        env["odometer"] = float(odometer_on_path(sp, len(self.path), p))
        return env

    def at(self, d: float, p: float, *, with_switch: bool = True) -> Quantities:
        sp = self.sp
        h = sp.W + d
        try:
            env = self.env(d, p)
            admitted = bool(self.start(env)) and not any(bool(g(env)) for g in self.earlier)
            s1, s2 = float(self.steer1(env)), float(self.steer2(env))
        except (EvalError, ArithmeticError, ValueError) as exc:
            regs = {"_h": h}
            return Quantities(d, p, regs, False, math.nan, math.nan, math.nan, math.nan, math.nan,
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
        return Quantities(d, p, regs, admitted, s1, s2, r1, r2, gamma, sw, length=q)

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

    def stop_true(self, env: Mapping[str, float], heading: float, q: Quantities,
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

    def clear(self, q: Quantities) -> tuple[bool, dict[str, Any]]:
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


def admits(fl: Floats, d: float) -> Callable[[float], bool]:
    """Whether the start guard admits ``(d, p)``, as a predicate of ``p``."""

    def pred(p: float) -> bool:
        return fl.at(d, p, with_switch=False).admitted

    return pred


def first(pred: Callable[[float], bool], lo: float, hi: float, n: int = 48,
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
