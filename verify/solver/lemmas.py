"""Sound lemmas about the trigonometric functions (the translator's default mode).

For the checks of a whole table, :class:`verify.solver.encode.Ctx` replaces an
application ``f(x)`` of ``sin cos tan asin acos atan atan2`` by a fresh variable
constrained by these lemmas: ranges, signs, magnitudes and chords
(:func:`range_lemmas`); consistency and monotonicity between two applications
of the same function (:func:`mono_domain`); inverse lemmas between
``atan``/``tan``, ``asin``/``sin`` and ``acos``/``cos`` (:func:`inverse_lemmas`);
and, at a constant argument (:func:`constant_value`), an enclosure of relative
half-width :data:`ENCLOSURE_REL` around the float value. None of them excludes
the true value of the function. (The geometry's exact mode is
:mod:`verify.solver.angles`.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import z3

from baliza.rules.expr import Call, Expr, Name
from baliza.rules.model import Table
from baliza.verify.solver.numerals import fraction, rational

#: Relative half-width of the enclosure of a transcendental value at a constant argument.
ENCLOSURE_REL = 1e-9

#: Rational enclosure of pi (strings: z3 values are made in the context of each query).
PI_LO = "3.14159265358979323"
PI_HI = "3.14159265358979324"

_INVERSE = {"atan": "tan", "asin": "sin", "acos": "cos"}


@dataclass
class App:
    """One application of a transcendental function and the variable standing for it."""

    func: str
    args: tuple[z3.ArithRef, ...]
    var: z3.ArithRef


def range_lemmas(f: str, args: Sequence[z3.ArithRef], y: z3.ArithRef, pi: z3.ArithRef,
                 half: z3.ArithRef) -> list[z3.BoolRef]:
    """Sound facts about ``y = f(*args)`` alone: range, sign, magnitude, chords."""
    x = args[0]
    if f == "atan":
        return [y > -half, y < half, (x > 0) == (y > 0), (x < 0) == (y < 0),
                z3.If(x >= 0, y <= x, y >= x),
                # concavity on [0, 1]: atan lies above its chord pi/4 * x there
                z3.Implies(z3.And(x >= 0, x <= 1), y >= pi / 4 * x),
                z3.Implies(z3.And(x <= 0, x >= -1), y <= pi / 4 * x)]
    if f == "asin":
        dom = z3.And(x >= -1, x <= 1)
        return [z3.Implies(dom, z3.And(y >= -half, y <= half, (x > 0) == (y > 0),
                                       (x < 0) == (y < 0), z3.If(x >= 0, y >= x, y <= x),
                                       # convexity on [0, 1]: the chord bounds asin
                                       z3.If(x >= 0, y <= half * x, y >= half * x)))]
    if f == "acos":
        dom = z3.And(x >= -1, x <= 1)
        return [z3.Implies(dom, z3.And(y >= 0, y <= pi, (x == 1) == (y == 0),
                                       (x > 0) == (y < half), (x < 0) == (y > half)))]
    if f == "sin":
        return [y >= -1, y <= 1, z3.If(x >= 0, y <= x, y >= x),
                z3.Implies(z3.And(x >= 0, x <= pi), y >= 0),
                z3.Implies(z3.And(x <= 0, x >= -pi), y <= 0)]
    if f == "cos":
        return [y >= -1, y <= 1, z3.Implies(z3.And(x >= -half, x <= half), y >= 0),
                y >= 1 - x * x / 2]
    if f == "tan":
        inside = z3.And(x > -half, x < half)
        return [z3.Implies(inside, z3.And((x > 0) == (y > 0), (x < 0) == (y < 0),
                                          z3.If(x >= 0, y >= x, y <= x)))]
    if f == "atan2":
        a, b = args
        return [y >= -pi, y <= pi, z3.Implies(a > 0, y > 0), z3.Implies(a < 0, y < 0),
                z3.Implies(z3.And(a == 0, b > 0), y == 0)]
    return []


def mono_domain(f: str, x: z3.ArithRef, xo: z3.ArithRef, half: z3.ArithRef) -> z3.BoolRef:
    """Where ``f`` is strictly monotone at both arguments ``x`` and ``xo``."""
    if f in ("asin", "acos"):
        return z3.And(x >= -1, x <= 1, xo >= -1, xo <= 1)
    if f == "tan":
        return z3.And(x > -half, x < half, xo > -half, xo < half)
    return z3.BoolVal(True, x.ctx)


def inverse_lemmas(f: str, args: Sequence[z3.ArithRef], y: z3.ArithRef, app: App,
                   half: z3.ArithRef, pi: z3.ArithRef) -> list[z3.BoolRef]:
    """Lemmas between an inverse function application and a forward one."""
    out: list[z3.BoolRef] = []
    pairs: list[tuple[str, z3.ArithRef, z3.ArithRef, z3.ArithRef, z3.ArithRef]] = []
    # (inverse func, its arg u, its value v, forward arg t, forward value T)
    if _INVERSE.get(f) == app.func:
        pairs.append((f, args[0], y, app.args[0], app.var))
    elif _INVERSE.get(app.func) == f:
        pairs.append((app.func, app.args[0], app.var, args[0], y))
    for inv, u, v, t, big_t in pairs:
        if inv == "atan":
            dom = z3.And(t > -half, t < half)
            dec = False
        elif inv == "asin":
            dom = z3.And(t >= -half, t <= half, u >= -1, u <= 1)
            dec = False
        else:
            dom = z3.And(t >= 0, t <= pi, u >= -1, u <= 1)
            dec = True
        lo, hi = (v >= t, v <= t) if dec else (v <= t, v >= t)
        out.append(z3.Implies(dom, z3.And(z3.Implies(u <= big_t, lo), z3.Implies(u >= big_t, hi),
                                          z3.Implies(v == t, u == big_t))))
    return out


def constant_value(e: Expr, table: Table) -> float | None:
    """The float value of ``e`` if it reads only constants, else ``None``."""
    from baliza.rules.evaluate import EvalError, compile_scalar

    if any(n.kind not in ("const", "param") for n in e.walk() if isinstance(n, Name)):
        return None
    try:
        v = float(compile_scalar(e)(dict(table.constants)))
    except (EvalError, KeyError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


_FLOAT_FUNCS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin,
                "acos": math.acos, "atan": math.atan}


def numeral_enclosure(f: str, args: Sequence[z3.ArithRef]) -> tuple[float, float] | None:
    """An interval holding ``f`` at arguments that are rational numerals (a register
    fixed to a replayed value, say), or ``None``.

    The float function is taken at the two floats next to the exact argument and
    widened by :data:`ENCLOSURE_REL` (the libm error is an ulp or two); every
    function here is monotone between them (``sin``/``cos`` move by at most their
    distance), and the arguments are kept away from the points where the slope is
    unbounded (the ends of the domain of ``asin``/``acos``, the poles of ``tan``)."""
    if f not in _FLOAT_FUNCS or len(args) != 1:
        return None
    a = fraction(args[0])
    if a is None or abs(a) > 1e15:
        return None
    lo_x, hi_x = math.nextafter(float(a), -math.inf), math.nextafter(float(a), math.inf)
    if f in ("asin", "acos") and not (-1 + 1e-6 < lo_x and hi_x < 1 - 1e-6):
        return None
    if f == "tan" and abs(math.cos(float(a))) < 1e-6:
        return None
    fn = _FLOAT_FUNCS[f]
    lo_y, hi_y = sorted((fn(lo_x), fn(hi_x)))
    if f in ("sin", "cos"):
        # not monotone: the value at the exact argument is within |f'| <= 1 times the
        # distance of the two floats of either end (the others are monotone there)
        lo_y, hi_y = lo_y - (hi_x - lo_x), hi_y + (hi_x - lo_x)
    pad = ENCLOSURE_REL * max(1.0, abs(lo_y), abs(hi_y))
    return lo_y - pad, hi_y + pad


def _enclose(v: z3.ArithRef, value: float) -> list[z3.BoolRef]:
    """``v`` within :data:`ENCLOSURE_REL` (relative) of the float ``value``."""
    delta = ENCLOSURE_REL * max(1.0, abs(value))
    return [v >= rational(value - delta, v.ctx), v <= rational(value + delta, v.ctx)]


class LemmaTrig:
    """The lemma-mode methods of :class:`verify.solver.encode.Ctx` (a mixin: the state
    it reads is the translator's): ``pi`` and the table's constants as enclosed
    terms, and the transcendental functions as variables constrained by the lemmas
    of this module."""

    if TYPE_CHECKING:
        table: Table
        prefix: str
        z3ctx: z3.Context
        side: list[z3.BoolRef]
        abstractions: set[str]
        _apps: list[App]
        _consts: dict[str, z3.ArithRef]
        _record: bool
        _pi: z3.ArithRef | None

        def fresh(self, base: str) -> z3.ArithRef: ...
        def num(self, e: Expr, env: Mapping[str, Any],
                when: z3.BoolRef | None = None) -> Any: ...

    @property
    def pi(self) -> z3.ArithRef:
        if self._pi is None:
            zc = self.z3ctx
            self._pi = z3.Real(f"{self.prefix}pi", zc)
            self.side.append(z3.And(z3.RealVal(PI_LO, zc) < self._pi,
                                    self._pi < z3.RealVal(PI_HI, zc)))
        return self._pi

    def const(self, name: str) -> z3.ArithRef:
        """The term of a table constant (vehicle, param or derived) or ``pi``/``deg``."""
        if name == "pi":
            return self.pi
        if name == "deg":
            return self.pi / 180
        if name in self._consts:
            return self._consts[name]
        decl = next((c for c in self.table.constants_decl if c.name == name), None)
        if decl is None:
            raise KeyError(name)
        record, self._record = self._record, False
        try:
            term = self.num(decl.expr, {})
        finally:
            self._record = record
        term = z3.simplify(term)
        if z3.is_rational_value(term):
            # rational arithmetic on literals: use the float the engine uses, exactly
            out = rational(decl.value, self.z3ctx)
        else:
            out = z3.Real(f"{self.prefix}{name}", self.z3ctx)
            self.side.append(out == term)
            self.side.extend(_enclose(out, decl.value))
            self.abstractions.add(f"constant {name} enclosed around its float value")
        self._consts[name] = out
        return out

    def _transcendental(self, e: Call, args: list[z3.ArithRef]) -> z3.ArithRef:
        f = e.func
        for app in self._apps:  # the same application twice: one variable
            if app.func == f and all(a.eq(b) for a, b in zip(app.args, args, strict=True)):
                return app.var
        y = self.fresh(f)
        x = args[0]
        pi = self.pi
        half = pi / 2
        lem = range_lemmas(f, args, y, pi, half)
        value = constant_value(e, self.table)
        if value is not None:
            lem += _enclose(y, value)
            self.abstractions.add(f"{f}({', '.join(str(a) for a in e.args)}) enclosed "
                                  "around its float value")
        elif (around := numeral_enclosure(f, args)) is not None:
            lem += [y >= rational(around[0], self.z3ctx), y <= rational(around[1], self.z3ctx)]
        else:
            self.abstractions.add(f"{f} abstracted by range/monotonicity lemmas")
        # consistency / monotonicity with earlier applications of the same function
        for app in self._apps:
            if app.func == f:
                same = z3.And(*[a == b for a, b in zip(app.args, args, strict=True)], self.z3ctx)
                lem.append(z3.Implies(same, app.var == y))
                if f in ("atan", "asin", "tan", "acos"):
                    xo = app.args[0]
                    ok = mono_domain(f, x, xo, half)
                    if f == "acos":
                        lem.append(z3.Implies(z3.And(ok, x < xo), y > app.var))
                    else:
                        lem.append(z3.Implies(z3.And(ok, x < xo), y < app.var))
                        lem.append(z3.Implies(z3.And(ok, x > xo), y > app.var))
                    if f == "acos":
                        lem.append(z3.Implies(z3.And(ok, x > xo), y < app.var))
            lem.extend(inverse_lemmas(f, args, y, app, half, pi))
        self._apps.append(App(f, tuple(args), y))
        self.side.extend(lem)
        return y
