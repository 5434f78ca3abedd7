"""Exact trigonometry: angles as (sin, cos) pairs, the translator's mode for the geometry.

The geometry of the S-shaped maneuver (Eq. 5 of the seed paper) only needs
angles through their sine and cosine, so with ``exact_trig=True`` the
translator (:class:`verify.solver.encode.Ctx`, whose methods of this mode are
:class:`ExactTrig`) represents an angle-valued expression as a pair :class:`Ang`
``(s, c)`` of z3 reals with ``s = sin``, ``c = cos`` instead of abstracting the
trigonometric functions:

``asin(x)``
    ``(x, q)`` with a fresh ``q >= 0``, ``q*q == 1 - x*x``; defined iff ``-1 <= x <= 1``.
``acos(x)``
    ``(q, x)``, the same ``q``.
``atan(x)``
    ``(x*k, k)`` with a fresh ``k > 0``, ``k*k*(1 + x*x) == 1``.
``atan2(y, x)``
    ``(y/r, x/r)`` with a fresh ``r > 0``, ``r*r == x*x + y*y``; defined iff ``r != 0``.
``heading`` (and registers latched from it)
    whatever pair the caller binds (a fresh ``(s, c)`` on the unit circle).
``a + b``, ``a - b``, ``-a`` on angles
    the addition theorems (exact).
``sin a``, ``cos a``, ``tan a``
    ``s``, ``c``, ``s / c`` (``tan`` defined iff ``c != 0``).
comparisons of angles
    ``a >= b`` becomes ``sin a >= sin b``, which is exact when both angles lie in
    [-pi/2, pi/2]; the condition ``cos a >= 0 and cos b >= 0`` is recorded in
    ``valid`` so that the caller proves it or reports ``unknown``.
an angle used as a number (``R * asin(x)``, an arc length; ``heading`` compared
with a register)
    its radian ``t``, a fresh real (:meth:`ExactTrig.radians`) linked soundly to its
    ``(s, c)``: ``|t| <= 1.5708``, ``sin t <= t <= tan t`` (for ``s >= 0``, mirrored
    below), and, against every other radian atom ``u`` of the context, the order
    of the sines is the order of the radians (``s_t < s_u <=> t < u``,
    ``s_t = s_u <=> t = u``: sin is strictly increasing on [-pi/2, pi/2]); valid
    when ``cos >= 0`` (recorded in ``valid``). Sums of angles that both have
    radians get the sum of the radians.
a number used as an angle (``30 deg`` compared with a heading)
    its sine and cosine evaluated in floats, as exact rationals (recorded in
    ``approximations``).

In this mode ``sqrt`` is eliminated exactly (``q >= 0``, ``q*q == x``), names are
looked up in the caller's environment first, and table constants (``pi`` too)
are the exact rationals of the floats the engine uses. Every fresh variable's
defining constraint goes to ``side`` guarded by its definedness condition (true
for every value of the other variables, so it never excludes a behaviour) and,
unguarded, to ``side_defined`` (for the queries restricted to where ``valid``
has been shown); every condition under which an operation is defined goes to
``valid``. :meth:`ExactTrig.tan_of` gives the tangent of an expression directly
where the inverse cancels (``tan(-atan(x)) = -x``), and :func:`reciprocal_times`
keeps the steering radius ``l / tan|steer|`` polynomial. What the translation
cannot express raises :class:`Unsupported`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import z3

from baliza.rules.expr import Binary, Call, Compare, Cond, Expr, Name, Unary
from baliza.verify.solver.numerals import numeral, rational

#: A rational just above pi/2 (a sound bound of the radian of an angle with cos >= 0).
HALF_PI_UP = "15708/10000"


class Unsupported(Exception):
    """An expression the exact translation cannot express (the caller reports ``unknown``)."""


@dataclass(frozen=True)
class Ang:
    """An angle as its sine and cosine (z3 reals); ``rad`` its value in radians once
    :meth:`ExactTrig.radians` has introduced it."""

    s: z3.ArithRef
    c: z3.ArithRef
    rad: z3.ArithRef | None = None

    def __neg__(self) -> Ang:
        return Ang(-self.s, self.c, None if self.rad is None else -self.rad)


class ExactTrig:
    """The exact-trigonometry methods of :class:`verify.solver.encode.Ctx` (a mixin:
    the state it reads is the translator's)."""

    if TYPE_CHECKING:
        z3ctx: z3.Context
        constants: Mapping[str, float]
        valid: list[tuple[str, z3.BoolRef]]
        approximations: set[str]
        atoms: list[Ang]
        _rad: dict[int, Ang]
        _keep: list[Ang]

        def fresh(self, base: str) -> z3.ArithRef: ...
        def add(self, fact: z3.BoolRef, when: z3.BoolRef | None = None) -> None: ...
        def num(self, e: Expr, env: Mapping[str, Any],
                when: z3.BoolRef | None = None) -> Any: ...
        def real(self, e: Expr, env: Mapping[str, Any]) -> z3.ArithRef: ...
        def bool(self, e: Expr, env: Mapping[str, Any],
                 when: z3.BoolRef | None = None) -> z3.BoolRef: ...
        def _val(self, e: Expr, env: Mapping[str, Any], w: z3.BoolRef | None) -> Any: ...
        def _arith(self, e: Binary, a: Any, b: Any, w: z3.BoolRef | None) -> Any: ...

    # -- angles ------------------------------------------------------------------

    def angle_var(self, base: str, *, s: z3.ArithRef | None = None,
                  c: z3.ArithRef | None = None) -> Ang:
        """A fresh angle on the unit circle with ``cos >= 0`` and its radian atom."""
        s = self.fresh(f"{base}.sin") if s is None else s
        c = self.fresh(f"{base}.cos") if c is None else c
        self.add(z3.And(s * s + c * c == 1, c >= 0))
        return self._atom(Ang(s, c), base)

    def radians(self, a: Ang, what: str) -> z3.ArithRef:
        """The radian value of an angle (a fresh atom, linked soundly to its sin/cos)."""
        if a.rad is not None:
            return a.rad
        hit = self._rad.get(id(a))
        if hit is not None and hit.rad is not None:
            return hit.rad
        self.valid.append((f"angle '{what}' outside [-90 deg, 90 deg] (its radian is "
                           "only linked to its sine there)", a.c >= 0))
        out = self._atom(a, "rad")
        self._rad[id(a)] = out
        assert out.rad is not None
        return out.rad

    def _atom(self, a: Ang, base: str) -> Ang:
        t = self.fresh(f"{base}.rad")
        s, c = a.s, a.c
        ok = c >= 0
        half_pi_up = z3.RealVal(HALF_PI_UP, self.z3ctx)
        link = z3.And(
            t <= half_pi_up, t >= -half_pi_up,
            z3.If(s >= 0, z3.And(s <= t, t * c <= s), z3.And(t <= s, s <= t * c)),
        )
        self.add(link, ok)
        for b in self.atoms:
            assert b.rad is not None
            mono = z3.And((s < b.s) == (t < b.rad), (s == b.s) == (t == b.rad))
            self.add(mono, z3.And(ok, b.c >= 0))
        out = Ang(s, c, t)
        self.atoms.append(out)
        self._keep.append(a)  # keeps id(a) of the cache unique
        return out

    def as_angle(self, v: Any, what: str) -> Ang:
        """``v`` as an angle: itself, or the sine and cosine of a constant in floats."""
        if isinstance(v, Ang):
            return v
        if isinstance(v, z3.BoolRef):
            raise Unsupported(f"a condition used as an angle in {what}")
        x = numeral(v)
        if x is None:
            raise Unsupported(
                f"'{what}' mixes an angle with a non-constant number; the geometry "
                "translation keeps angles as (sin, cos) pairs"
            )
        self.approximations.add(f"sin/cos of the constant {x!r} evaluated in floats")
        return Ang(rational(math.sin(x), self.z3ctx), rational(math.cos(x), self.z3ctx))

    # -- the translator's nodes in this mode -------------------------------------

    def _exact_name(self, e: Name, env: Mapping[str, Any]) -> Any:
        if e.id in env:
            return env[e.id]
        if e.id in self.constants:
            if e.id == "pi":
                self.approximations.add("pi as the rational of its float")
            return rational(float(self.constants[e.id]), self.z3ctx)
        raise Unsupported(f"'{e.id}' has no value at this point of the maneuver")

    def _as_radians(self, e: Binary | Compare, a: Any, b: Any) -> tuple[Any, Any]:
        # an angle used as a number: its radian
        if isinstance(a, Ang):
            a = self.radians(a, str(e.left))
        if isinstance(b, Ang):
            b = self.radians(b, str(e.right))
        return a, b

    def _angle_binary(self, e: Binary, a: Any, b: Any, w: z3.BoolRef | None) -> Any:
        mixed = any(not isinstance(v, Ang) and numeral(v) is None for v in (a, b))
        if e.op in ("*", "/", "**") or mixed:
            return self._arith(e, *self._as_radians(e, a, b), w)
        x, y = self.as_angle(a, str(e)), self.as_angle(b, str(e))
        if e.op == "-":
            y = -y
        rad = None
        if x.rad is not None and y.rad is not None:
            rad = x.rad + y.rad
        return Ang(z3.simplify(x.s * y.c + x.c * y.s), z3.simplify(x.c * y.c - x.s * y.s), rad)

    def _angle_compare(self, e: Compare, a: Any, b: Any) -> tuple[Any, Any]:
        mixed = any(not isinstance(v, Ang) and numeral(v) is None for v in (a, b))
        if mixed:  # an angle against a non-constant number: compare radians
            return self._as_radians(e, a, b)
        x, y = self.as_angle(a, str(e)), self.as_angle(b, str(e))
        self.valid.append((f"angle comparison '{e}' outside [-90 deg, 90 deg]",
                           z3.And(x.c >= 0, y.c >= 0)))
        return x.s, y.s

    def _exact_cond(self, e: Cond, env: Mapping[str, Any]) -> Any:
        t = self.bool(e.test, env)
        x, y = self._val(e.body, env, None), self._val(e.orelse, env, None)
        if isinstance(x, Ang) or isinstance(y, Ang):
            xa, ya = self.as_angle(x, str(e)), self.as_angle(y, str(e))
            return Ang(z3.If(t, xa.s, ya.s), z3.If(t, xa.c, ya.c))
        return z3.If(t, x, y)

    def _exact_sqrt(self, x: z3.ArithRef) -> z3.ArithRef:
        q = self.fresh("sqrt")
        self.add(z3.And(q >= 0, q * q == x), x >= 0)
        self.valid.append(("sqrt of a negative number", x >= 0))
        return q

    def _asin_like(self, x: z3.ArithRef, name: str) -> z3.ArithRef:
        q = self.fresh(f"{name}.cos")
        dom = z3.And(x >= -1, x <= 1)
        self.add(z3.And(q >= 0, q * q == 1 - x * x), dom)
        self.valid.append((f"{name} argument outside [-1, 1]", dom))
        return q

    def _exact_call(self, e: Call, args: list[Any]) -> Any:
        f = e.func
        if f in ("sin", "cos", "tan"):
            a = args[0]
            if not isinstance(a, Ang):
                x = numeral(a)
                if x is None:
                    raise Unsupported(f"'{e}': {f} of a non-angle, non-constant number")
                self.approximations.add(f"{f}({x!r}) evaluated in floats")
                return rational(getattr(math, f)(x), self.z3ctx)
            if f == "sin":
                return a.s
            if f == "cos":
                return a.c
            self.valid.append((f"tan of an angle of 90 deg in '{e}'", a.c != 0))
            return a.s / a.c
        if any(isinstance(a, Ang) for a in args):
            raise Unsupported(f"'{e}': {f} of an angle")
        if f == "sqrt":
            return self._exact_sqrt(args[0])
        if f == "asin":
            return Ang(args[0], self._asin_like(args[0], "asin"))
        if f == "acos":
            return Ang(self._asin_like(args[0], "acos"), args[0])
        if f == "atan":
            x = args[0]
            k = self.fresh("atan.cos")
            self.add(z3.And(k > 0, k * k * (1 + x * x) == 1))
            return Ang(x * k, k)
        if f == "atan2":
            y, x = args
            r = self.fresh("atan2.r")
            self.add(z3.And(r >= 0, r * r == x * x + y * y))
            self.valid.append((f"atan2(0, 0) in '{e}'", z3.Or(x != 0, y != 0)))
            return Ang(y / r, x / r)
        raise Unsupported(f"unknown function {f}")

    # -- tangents ------------------------------------------------------------------

    def tan_of(self, e: Expr, env: Mapping[str, Any]) -> z3.ArithRef:
        """``tan`` of an angle-valued expression, cancelling ``tan(atan x) = x``."""
        if isinstance(e, Unary) and e.op == "-":
            return -self.tan_of(e.operand, env)
        if isinstance(e, Call) and e.func == "atan":
            return self.real(e.args[0], env)
        if isinstance(e, Call) and e.func == "atan2":
            y, x = self.real(e.args[0], env), self.real(e.args[1], env)
            self.valid.append((f"atan2 with a non-positive second argument in '{e}'", x > 0))
            return y / x
        v = self.num(e, env)
        if isinstance(v, Ang):
            self.valid.append((f"tan of 90 deg in '{e}'", v.c != 0))
            return v.s / v.c
        x = numeral(v)
        if x is None:
            raise Unsupported(f"'{e}' is not an angle with a known tangent")
        self.approximations.add(f"tan({x!r}) evaluated in floats")
        return rational(math.tan(x), self.z3ctx)


def reciprocal_times(k: z3.ArithRef, t: z3.ArithRef) -> z3.ArithRef:
    """``k / t``, simplified structurally when ``t`` is ``+-k / x`` (then ``+-x``)."""
    t = z3.simplify(t)
    sign = 1
    if z3.is_mul(t) and t.num_args() == 2 and numeral(t.arg(0)) == -1.0:
        sign, t = -1, t.arg(1)
    if z3.is_div(t):
        num, den = t.arg(0), t.arg(1)
        if numeral(num) is not None and numeral(num) == numeral(k):
            return den if sign == 1 else -den
        return (k * den / num) if sign == 1 else -(k * den / num)
    return k / t if sign == 1 else -(k / t)
