"""Rule expressions as z3 terms for the geometry obligations, with trig eliminated exactly.

The geometry of the S-shaped maneuver (Eq. 5 of the seed paper) only needs
angles through their sine and cosine, so this translator represents an
angle-valued expression as a pair :class:`Ang` ``(s, c)`` of z3 reals with
``s = sin``, ``c = cos`` instead of abstracting the trigonometric functions:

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
    :attr:`Trans.valid` so that the caller proves it or reports ``unknown``.
an angle used as a number (``R * asin(x)``, an arc length; ``heading`` compared
with a register)
    its radian ``t``, a fresh real (:meth:`Trans.radians`) linked soundly to its
    ``(s, c)``: ``|t| <= 1.5708``, ``sin t <= t <= tan t`` (for ``s >= 0``, mirrored
    below), and, against every other radian atom ``u`` of the context, the order
    of the sines is the order of the radians (``s_t < s_u <=> t < u``,
    ``s_t = s_u <=> t = u``: sin is strictly increasing on [-pi/2, pi/2]); valid
    when ``cos >= 0`` (recorded in :attr:`Trans.valid`). Sums of angles that both
    have radians get the sum of the radians.
a number used as an angle (``30 deg`` compared with a heading)
    its sine and cosine evaluated in floats, as exact rationals (recorded in
    :attr:`Trans.approximations`).

``sqrt`` is eliminated exactly (``q >= 0``, ``q*q == x``), ``abs``/``min``/``max``
and ``if``/``else`` become ``If`` terms. Table constants (vehicle, params,
derived) are the exact rationals of the floats the engine uses. Every fresh
variable's defining constraint goes to :attr:`Trans.side` (true for every value
of the other variables, so it never excludes a behaviour); every condition
under which an operation is defined goes to :attr:`Trans.valid`.

:func:`tan_of` gives the tangent of an expression directly where the inverse
cancels (``tan(-atan(x)) = -x``), which keeps the steering radius
``l / tan|steer|`` polynomial.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import z3

from baliza.rules.expr import Binary, BoolLit, BoolOp, Call, Compare, Cond, Expr, Name, Num, Unary


class Unsupported(Exception):
    """An expression the exact translation cannot express (the caller reports ``unknown``)."""


def rational(value: float) -> z3.ArithRef:
    """The exact rational value of a float as a z3 real."""
    fr = Fraction(value)
    return z3.RealVal(f"{fr.numerator}/{fr.denominator}")


def to_float(val: Any) -> float:
    """A float for a z3 numeral (rational or algebraic) of a model."""
    if z3.is_rational_value(val):
        return float(Fraction(val.numerator_as_long(), val.denominator_as_long()))
    if z3.is_algebraic_value(val):
        approx = val.approx(30)
        return float(Fraction(approx.numerator_as_long(), approx.denominator_as_long()))
    if z3.is_int_value(val):
        return float(val.as_long())
    raise ValueError(f"not a numeral: {val}")


@dataclass(frozen=True)
class Ang:
    """An angle as its sine and cosine (z3 reals); ``rad`` its value in radians once
    :meth:`Trans.radians` has introduced it."""

    s: z3.ArithRef
    c: z3.ArithRef
    rad: z3.ArithRef | None = None


#: A rational just above pi/2 (a sound bound of the radian of an angle with cos >= 0).
HALF_PI_UP = z3.RealVal("15708/10000")


Value = Any  # z3.ArithRef | z3.BoolRef | Ang


def _numeral(t: z3.ArithRef) -> float | None:
    t = z3.simplify(t)
    if z3.is_rational_value(t):
        return to_float(t)
    return None


@dataclass
class Trans:
    """One translation context.

    Parameters
    ----------
    constants : mapping of str to float
        Table constants (``Table.constants``) [mm, rad].
    prefix : str
        Prefix of fresh variable names.

    Attributes
    ----------
    side : list of z3.BoolRef
        Defining constraints of the fresh variables, in the form that holds where
        the operation is defined (assert them in queries restricted to points
        where :attr:`valid` has been shown).
    side_weak : list of z3.BoolRef
        The same constraints guarded by their definedness condition (true for every
        value of the other variables); used to show :attr:`valid`.
    valid : list of (str, z3.BoolRef)
        Conditions under which the translated expressions are defined and the
        angle comparisons exact; the caller must show they hold.
    approximations : set of str
        Float evaluations used (trig of constants).
    """

    constants: Mapping[str, float]
    prefix: str = "g"
    side: list[z3.BoolRef] = field(default_factory=list)
    side_weak: list[z3.BoolRef] = field(default_factory=list)
    valid: list[tuple[str, z3.BoolRef]] = field(default_factory=list)
    approximations: set[str] = field(default_factory=set)
    atoms: list[Ang] = field(default_factory=list)
    _n: int = 0
    _rad: dict[int, Ang] = field(default_factory=dict)
    _keep: list[Ang] = field(default_factory=list)

    def add(self, fact: z3.BoolRef, when: z3.BoolRef | None = None) -> None:
        """Record a defining constraint ``fact`` that holds wherever ``when`` does."""
        self.side.append(fact)
        self.side_weak.append(fact if when is None else z3.Implies(when, fact))

    def fresh(self, base: str) -> z3.ArithRef:
        self._n += 1
        return z3.Real(f"{self.prefix}.{base}.{self._n}")

    def define(self, base: str, term: z3.ArithRef) -> z3.ArithRef:
        """A fresh variable equal to ``term`` (a top-level division is multiplied out)."""
        v = self.fresh(base)
        if z3.is_div(term):
            num, den = term.arg(0), term.arg(1)
            self.add(v * den == num, den != 0)
            self.valid.append((f"{base}: division by zero", den != 0))
        else:
            self.add(v == term)
        return v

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
        link = z3.And(
            t <= HALF_PI_UP, t >= -HALF_PI_UP,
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

    def as_angle(self, v: Value, what: str) -> Ang:
        if isinstance(v, Ang):
            return v
        if isinstance(v, z3.BoolRef):
            raise Unsupported(f"a condition used as an angle in {what}")
        x = _numeral(v)
        if x is None:
            raise Unsupported(
                f"'{what}' mixes an angle with a non-constant number; the geometry "
                "translation keeps angles as (sin, cos) pairs"
            )
        self.approximations.add(f"sin/cos of the constant {x!r} evaluated in floats")
        return Ang(rational(math.sin(x)), rational(math.cos(x)))

    def _asin_like(self, x: z3.ArithRef, name: str) -> z3.ArithRef:
        q = self.fresh(f"{name}.cos")
        dom = z3.And(x >= -1, x <= 1)
        self.add(z3.And(q >= 0, q * q == 1 - x * x), dom)
        self.valid.append((f"{name} argument outside [-1, 1]", dom))
        return q

    # -- compilation -------------------------------------------------------------

    def num(self, e: Expr, env: Mapping[str, Value]) -> Value:
        """Compile a numeric expression: a z3 real or an :class:`Ang`."""
        out = self._val(e, env)
        if isinstance(out, z3.BoolRef):
            raise Unsupported(f"expected a number in '{e}'")
        return out

    def real(self, e: Expr, env: Mapping[str, Value]) -> z3.ArithRef:
        out = self.num(e, env)
        if isinstance(out, Ang):
            raise Unsupported(f"'{e}' is an angle; the geometry needs its sine or tangent")
        return out

    def bool(self, e: Expr, env: Mapping[str, Value]) -> z3.BoolRef:
        out = self._val(e, env)
        if not isinstance(out, z3.BoolRef):
            raise Unsupported(f"expected a condition in '{e}'")
        return out

    def _val(self, e: Expr, env: Mapping[str, Value]) -> Value:
        if isinstance(e, Num):
            return rational(e.value)
        if isinstance(e, BoolLit):
            return z3.BoolVal(e.value)
        if isinstance(e, Name):
            if e.id in env:
                return env[e.id]
            if e.id in self.constants:
                if e.id == "pi":
                    self.approximations.add("pi as the rational of its float")
                return rational(float(self.constants[e.id]))
            raise Unsupported(f"'{e.id}' has no value at this point of the maneuver")
        if isinstance(e, Unary):
            a = self._val(e.operand, env)
            if e.op == "not":
                return z3.Not(a)
            if isinstance(a, Ang):
                return Ang(-a.s, a.c, None if a.rad is None else -a.rad)
            return -a
        if isinstance(e, Binary):
            a, b = self._val(e.left, env), self._val(e.right, env)
            if isinstance(a, Ang) or isinstance(b, Ang):
                mixed = any(not isinstance(v, Ang) and _numeral(v) is None for v in (a, b))
                if e.op in ("*", "/", "**") or mixed:
                    # an angle used as a number: its radian
                    if isinstance(a, Ang):
                        a = self.radians(a, str(e.left))
                    if isinstance(b, Ang):
                        b = self.radians(b, str(e.right))
                    return self._arith(e, a, b)
                x, y = self.as_angle(a, str(e)), self.as_angle(b, str(e))
                if e.op == "-":
                    y = Ang(-y.s, y.c, None if y.rad is None else -y.rad)
                rad = None
                if x.rad is not None and y.rad is not None:
                    rad = x.rad + y.rad
                return Ang(z3.simplify(x.s * y.c + x.c * y.s), z3.simplify(x.c * y.c - x.s * y.s),
                           rad)
            return self._arith(e, a, b)
        if isinstance(e, Compare):
            return self._compare(e, env)
        if isinstance(e, BoolOp):
            parts = [self.bool(v, env) for v in e.values]
            return z3.And(*parts) if e.op == "and" else z3.Or(*parts)
        if isinstance(e, Cond):
            return self._cond(e, env)
        if isinstance(e, Call):
            return self._call(e, env)
        raise Unsupported(f"unknown expression node {type(e).__name__}")

    def _arith(self, e: Binary, a: Any, b: Any) -> Value:
        if e.op == "+":
            return a + b
        if e.op == "-":
            return a - b
        if e.op == "*":
            return a * b
        if e.op == "/":
            self.valid.append((f"division by zero in '{e}'", b != 0))
            return a / b
        assert isinstance(e.right, Num)
        if e.right.value == 0.5:
            return self._sqrt(a)
        out: z3.ArithRef = z3.RealVal(1)
        for _ in range(int(e.right.value)):
            out = out * a
        return z3.simplify(out) if int(e.right.value) == 0 else out

    def _compare(self, e: Compare, env: Mapping[str, Value]) -> z3.BoolRef:
        a, b = self._val(e.left, env), self._val(e.right, env)
        if isinstance(a, Ang) or isinstance(b, Ang):
            mixed = any(not isinstance(v, Ang) and _numeral(v) is None for v in (a, b))
            if mixed:  # an angle against a non-constant number: compare radians
                if isinstance(a, Ang):
                    a = self.radians(a, str(e.left))
                if isinstance(b, Ang):
                    b = self.radians(b, str(e.right))
            else:
                x, y = self.as_angle(a, str(e)), self.as_angle(b, str(e))
                self.valid.append((f"angle comparison '{e}' outside [-90 deg, 90 deg]",
                                   z3.And(x.c >= 0, y.c >= 0)))
                a, b = x.s, y.s
        ops = {
            "<": lambda p, q: p < q,
            "<=": lambda p, q: p <= q,
            ">": lambda p, q: p > q,
            ">=": lambda p, q: p >= q,
            "==": lambda p, q: p == q,
            "!=": lambda p, q: p != q,
        }
        return ops[e.op](a, b)

    def _cond(self, e: Cond, env: Mapping[str, Value]) -> Value:
        t = self.bool(e.test, env)
        x, y = self._val(e.body, env), self._val(e.orelse, env)
        if isinstance(x, Ang) or isinstance(y, Ang):
            xa, ya = self.as_angle(x, str(e)), self.as_angle(y, str(e))
            return Ang(z3.If(t, xa.s, ya.s), z3.If(t, xa.c, ya.c))
        return z3.If(t, x, y)

    def _sqrt(self, x: z3.ArithRef) -> z3.ArithRef:
        q = self.fresh("sqrt")
        self.add(z3.And(q >= 0, q * q == x), x >= 0)
        self.valid.append(("sqrt of a negative number", x >= 0))
        return q

    def _call(self, e: Call, env: Mapping[str, Value]) -> Value:
        f = e.func
        args = [self._val(a, env) for a in e.args]
        if f in ("sin", "cos", "tan"):
            a = args[0]
            if not isinstance(a, Ang):
                x = _numeral(a)
                if x is None:
                    raise Unsupported(f"'{e}': {f} of a non-angle, non-constant number")
                self.approximations.add(f"{f}({x!r}) evaluated in floats")
                return rational(getattr(math, f)(x))
            if f == "sin":
                return a.s
            if f == "cos":
                return a.c
            self.valid.append((f"tan of an angle of 90 deg in '{e}'", a.c != 0))
            return a.s / a.c
        if f == "abs":
            a = args[0]
            if isinstance(a, Ang):
                return Ang(z3.If(a.s >= 0, a.s, -a.s), a.c)
            return z3.If(a >= 0, a, -a)
        if f in ("min", "max"):
            if any(isinstance(a, Ang) for a in args):
                raise Unsupported(f"'{e}': min/max of angles")
            acc = args[0]
            for a in args[1:]:
                acc = z3.If(a < acc, a, acc) if f == "min" else z3.If(a > acc, a, acc)
            return acc
        if any(isinstance(a, Ang) for a in args):
            raise Unsupported(f"'{e}': {f} of an angle")
        if f == "sqrt":
            return self._sqrt(args[0])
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

    def tan_of(self, e: Expr, env: Mapping[str, Value]) -> z3.ArithRef:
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
        x = _numeral(v)
        if x is None:
            raise Unsupported(f"'{e}' is not an angle with a known tangent")
        self.approximations.add(f"tan({x!r}) evaluated in floats")
        return rational(math.tan(x))


def reciprocal_times(k: z3.ArithRef, t: z3.ArithRef) -> z3.ArithRef:
    """``k / t``, simplified structurally when ``t`` is ``+-k / x`` (then ``+-x``)."""
    t = z3.simplify(t)
    sign = 1
    if z3.is_mul(t) and t.num_args() == 2 and _numeral(t.arg(0)) == -1.0:
        sign, t = -1, t.arg(1)
    if z3.is_div(t):
        num, den = t.arg(0), t.arg(1)
        if _numeral(num) is not None and _numeral(num) == _numeral(k):
            return den if sign == 1 else -den
        return (k * den / num) if sign == 1 else -(k * den / num)
    return k / t if sign == 1 else -(k / t)
