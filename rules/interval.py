"""The interval backend of the expression tree: sound enclosures, vectorised over lanes.

A number is enclosed by an :class:`Interval` (two float arrays ``lo <= hi``, one
lane per cell or branch); a condition by a :class:`Bool3` (``may_true``,
``may_false``: both set is *maybe*). :func:`compile_interval` turns the parsed
tree (:mod:`rules.expr`) into closures once, like :mod:`rules.evaluate`.

Soundness: for every lane and every assignment of plain floats inside the input
intervals, the value the scalar backend (:func:`rules.evaluate.compile_scalar`,
the reference engine's arithmetic) computes lies inside the result, and a
condition that it evaluates to true (false) has ``may_true`` (``may_false``)
set. ``+ - * /`` are correctly rounded and monotone in IEEE 754, so the float
endpoint results already enclose the float results; every result is then rounded
outward by one ulp (:func:`numpy.nextafter`), so it also encloses the exact real
value. ``sqrt sin cos tan asin acos atan atan2`` are widened by
:data:`LIBM_ULPS` ulps for the error of the C library (which is below one ulp
for the common ``libm`` implementations). A partial operation that may fail
(division by an interval holding 0, ``sqrt`` of a possibly negative number,
``asin`` outside [-1, 1]) sets the lane in the returned error mask: where the
scalar backend would raise :class:`~rules.evaluate.EvalError` the mask is set.
"""

from __future__ import annotations

import math
from collections import ChainMap
from collections.abc import Callable, Mapping, MutableMapping
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from baliza.rules.expr import (
    CONSTANTS,
    Binary,
    BoolLit,
    BoolOp,
    Call,
    Compare,
    Cond,
    Expr,
    Name,
    Num,
    Unary,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: ulps added on each side of a C-library function's result
LIBM_ULPS = 4
_INF = np.inf


#: 2**-52: ``abs(a) * _EPS`` is at least the spacing of the floats at ``a`` (exact for a
#: normal product; a subnormal one rounds to a multiple of 2**-1074 no smaller)
_EPS = 2.0 ** -52
#: the smallest subnormal, so that 0 moves too
_TINY = 2.0 ** -1074


def _down(a: Any, ulps: int = 1) -> FloatArray:
    """A float at or below ``a`` minus ``ulps`` spacings of the floats at ``a`` (so at or
    below ``nextafter`` applied ``ulps`` times towards -inf).

    ``a - (|a| ulps 2**-52 + ulps 2**-1074)`` in round-to-nearest: the subtrahend is at
    least ``ulps`` spacings, ``a`` minus that many spacings is a float, and rounding is
    monotone. Five array operations instead of ``nextafter``, which costs about five
    times as much as all of them on large arrays. Where ``a`` is infinite the difference is NaN and
    ``fmin`` keeps ``a``.
    """
    a = np.asarray(a, dtype=float)
    return np.asarray(np.fmin(a - (np.abs(a) * (ulps * _EPS) + ulps * _TINY), a))


def _up(a: Any, ulps: int = 1) -> FloatArray:
    """A float at or above ``a`` plus ``ulps`` spacings (the mirror of :func:`_down`)."""
    a = np.asarray(a, dtype=float)
    return np.asarray(np.fmax(a + (np.abs(a) * (ulps * _EPS) + ulps * _TINY), a))


def _widen(lo: Any, hi: Any, ulps: int = LIBM_ULPS) -> tuple[FloatArray, FloatArray]:
    return _down(lo, ulps), _up(hi, ulps)


@dataclass(frozen=True)
class Interval:
    """An enclosure ``[lo, hi]`` per lane [any unit]; ``lo``/``hi`` broadcast together.

    Examples
    --------
    >>> a = Interval.point(0.1) + Interval.point(0.2)
    >>> bool(a.lo[()] <= 0.1 + 0.2 <= a.hi[()])
    True
    """

    lo: FloatArray
    hi: FloatArray

    @staticmethod
    def point(v: Any) -> Interval:
        """The degenerate interval of the float(s) ``v`` (no widening)."""
        a = np.asarray(v, dtype=float)
        return Interval(a, a)

    @staticmethod
    def of(lo: Any, hi: Any) -> Interval:
        """``[lo, hi]`` as arrays."""
        return Interval(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))

    def __add__(self, o: Interval) -> Interval:
        return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))

    def __sub__(self, o: Interval) -> Interval:
        return Interval(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __mul__(self, o: Interval) -> Interval:
        if o.lo is o.hi and np.ndim(o.lo) == 0 and math.isfinite(float(o.lo)) \
                and float(o.lo) != 0.0:
            # a nonzero finite constant: two products, in the order of its sign
            c = float(o.lo)
            a, b = self.lo * c, self.hi * c
            return Interval(_down(a), _up(b)) if c > 0 else Interval(_down(b), _up(a))
        with np.errstate(invalid="ignore"):
            p1, p2 = self.lo * o.lo, self.lo * o.hi
            p3, p4 = self.hi * o.lo, self.hi * o.hi
        # fmin/fmax skip NaN: 0 * inf, where the factor 0 is exact
        lo = np.fmin(np.fmin(p1, p2), np.fmin(p3, p4))
        hi = np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))
        return Interval(_down(np.where(np.isnan(lo), 0.0, lo)),
                        _up(np.where(np.isnan(hi), 0.0, hi)))

    def width(self) -> FloatArray:
        """``hi - lo`` (rounded up)."""
        return _up(self.hi - self.lo)

    def hull(self, o: Interval) -> Interval:
        """The smallest interval holding both."""
        return Interval(np.minimum(self.lo, o.lo), np.maximum(self.hi, o.hi))

    def take(self, idx: Any) -> Interval:
        """The lanes ``idx`` (an index or mask array)."""
        lo, hi = np.broadcast_arrays(self.lo, self.hi)
        if lo.ndim == 0:  # one value for every lane
            ix = np.asarray(idx)
            n = int(ix.sum()) if ix.dtype == bool else int(ix.size)
            return Interval(np.full(n, float(lo)), np.full(n, float(hi)))
        return Interval(lo[idx], hi[idx])

    def contains(self, v: Any) -> BoolArray:
        """Whether the float(s) ``v`` lie inside."""
        return np.asarray((self.lo <= v) & (v <= self.hi))


def divide(a: Interval, b: Interval) -> tuple[Interval, BoolArray]:
    """``a / b`` and the lanes where ``b`` may be 0 (the division may fail)."""
    err = np.asarray((b.lo <= 0.0) & (b.hi >= 0.0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q = np.stack(np.broadcast_arrays(a.lo / b.lo, a.lo / b.hi, a.hi / b.lo, a.hi / b.hi))
    lo = np.where(err, -_INF, np.nanmin(np.where(np.isnan(q), _INF, q), axis=0))
    hi = np.where(err, _INF, np.nanmax(np.where(np.isnan(q), -_INF, q), axis=0))
    return Interval(_down(lo), _up(hi)), err


def power(a: Interval, n: float) -> tuple[Interval, BoolArray]:
    """``a ** n`` for a literal ``n`` in 0..8 or 0.5, and the lanes where it may fail."""
    none = np.zeros(np.broadcast(a.lo, a.hi).shape, dtype=bool)
    if n == 0:
        one = np.ones_like(none, dtype=float)
        return Interval(one, one), none
    if n == 0.5:
        return sqrt(a)
    k = int(n)
    with np.errstate(over="ignore"):
        plo, phi = a.lo ** k, a.hi ** k
    if k % 2 == 1:
        lo_o, hi_o = _widen(plo, phi, LIBM_ULPS + k)
        return Interval(lo_o, hi_o), np.asarray(~np.isfinite(lo_o) | ~np.isfinite(hi_o))
    lo = np.where((a.lo <= 0) & (a.hi >= 0), 0.0, np.minimum(plo, phi))
    hi = np.maximum(plo, phi)
    # math.pow is correctly rounded for small integer powers in practice; widen as libm
    lo_w, hi_w = _widen(lo, hi, LIBM_ULPS + k)
    return Interval(np.maximum(lo_w, 0.0), hi_w), np.asarray(~np.isfinite(hi_w))


def sqrt(a: Interval) -> tuple[Interval, BoolArray]:
    """``sqrt(a)`` and the lanes where ``a`` may be negative."""
    err = np.asarray(a.lo < 0)
    with np.errstate(invalid="ignore"):
        lo, hi = _widen(np.sqrt(np.maximum(a.lo, 0.0)), np.sqrt(np.maximum(a.hi, 0.0)))
    return Interval(np.maximum(lo, 0.0), hi), err


def _exact_zero(a: Interval) -> BoolArray:
    return np.asarray((a.lo == 0.0) & (a.hi == 0.0))


def _monotone(fn: Callable[[Any], Any], a: Interval, keep_zero: bool) -> Interval:
    lo, hi = _widen(fn(a.lo), fn(a.hi))
    if keep_zero:  # f(0) = 0 exactly in IEEE 754 C libraries (sin, tan, atan, asin)
        z = _exact_zero(a)
        lo, hi = np.where(z, 0.0, lo), np.where(z, 0.0, hi)
    return Interval(lo, hi)


def sin(a: Interval) -> Interval:
    """``sin(a)``: endpoints, plus +-1 where a peak lies inside."""
    return _periodic(np.sin, a, np.pi / 2)


def cos(a: Interval) -> Interval:
    """``cos(a)``: endpoints, plus +-1 where a peak lies inside."""
    out = _periodic(np.cos, a, 0.0)
    z = _exact_zero(a)  # cos(0) = 1 exactly
    return Interval(np.where(z, 1.0, out.lo), np.where(z, 1.0, out.hi))


def _periodic(fn: Callable[[Any], Any], a: Interval, peak: float) -> Interval:
    """``fn`` = sin or cos: maxima at ``peak + 2 k pi``, minima at ``peak + pi + 2 k pi``."""
    lo_v, hi_v = fn(a.lo), fn(a.hi)
    lo = np.minimum(lo_v, hi_v)
    hi = np.maximum(lo_v, hi_v)
    two_pi = 2 * np.pi
    with np.errstate(invalid="ignore"):
        # a maximum inside [lo, hi]: some k with peak + 2 k pi in it (with slack)
        k_max = np.ceil((a.lo - peak) / two_pi - 1e-9)
        has_max = peak + k_max * two_pi <= a.hi + 1e-9
        k_min = np.ceil((a.lo - peak - np.pi) / two_pi - 1e-9)
        has_min = peak + np.pi + k_min * two_pi <= a.hi + 1e-9
    big = ~np.isfinite(a.lo) | ~np.isfinite(a.hi) | ((a.hi - a.lo) >= two_pi)
    hi = np.where(has_max | big, 1.0, hi)
    lo = np.where(has_min | big, -1.0, lo)
    lo_w, hi_w = _widen(lo, hi)
    return Interval(np.maximum(lo_w, -1.0), np.minimum(hi_w, 1.0))


def tan(a: Interval) -> Interval:
    """``tan(a)``; ``[-inf, inf]`` where a pole (pi/2 + k pi) may lie inside."""
    with np.errstate(invalid="ignore"):
        k = np.ceil((a.lo - np.pi / 2) / np.pi - 1e-9)
        pole = (np.pi / 2 + k * np.pi <= a.hi + 1e-9) | ~np.isfinite(a.lo) | ~np.isfinite(a.hi)
    out = _monotone(np.tan, a, keep_zero=True)
    return Interval(np.where(pole, -_INF, out.lo), np.where(pole, _INF, out.hi))


def asin(a: Interval) -> tuple[Interval, BoolArray]:
    """``asin(a)`` and the lanes where ``a`` may leave [-1, 1]."""
    err = np.asarray((a.lo < -1.0) | (a.hi > 1.0))
    c = Interval(np.clip(a.lo, -1.0, 1.0), np.clip(a.hi, -1.0, 1.0))
    out = _monotone(np.arcsin, c, keep_zero=True)
    half_pi = np.pi / 2 + 1e-15
    return Interval(np.maximum(out.lo, -half_pi), np.minimum(out.hi, half_pi)), err


def acos(a: Interval) -> tuple[Interval, BoolArray]:
    """``acos(a)`` (decreasing) and the lanes where ``a`` may leave [-1, 1]."""
    err = np.asarray((a.lo < -1.0) | (a.hi > 1.0))
    lo, hi = _widen(np.arccos(np.clip(a.hi, -1.0, 1.0)), np.arccos(np.clip(a.lo, -1.0, 1.0)))
    return Interval(np.maximum(lo, 0.0), hi), err


def atan(a: Interval) -> Interval:
    """``atan(a)`` (increasing)."""
    return _monotone(np.arctan, a, keep_zero=True)


def atan2(y: Interval, x: Interval) -> Interval:
    """``atan2(y, x)``: the corner angles where the box misses the origin and the
    negative x-axis (the branch cut), else ``[-pi, pi]``."""
    cut = (x.lo <= 0) & (y.lo <= 0) & (y.hi >= 0)
    corners = np.stack(np.broadcast_arrays(np.arctan2(y.lo, x.lo), np.arctan2(y.lo, x.hi),
                                           np.arctan2(y.hi, x.lo), np.arctan2(y.hi, x.hi)))
    lo, hi = _widen(corners.min(axis=0), corners.max(axis=0))
    pi_hi = _up(np.pi)
    return Interval(np.where(cut, -pi_hi, lo), np.where(cut, pi_hi, hi))


def absolute(a: Interval) -> Interval:
    """``abs(a)``."""
    lo = np.where((a.lo <= 0) & (a.hi >= 0), 0.0, np.minimum(np.abs(a.lo), np.abs(a.hi)))
    return Interval(lo, np.maximum(np.abs(a.lo), np.abs(a.hi)))


@dataclass(frozen=True)
class Bool3:
    """A three-valued condition per lane: true, false or maybe (both flags set)."""

    may_true: BoolArray
    may_false: BoolArray

    @property
    def true(self) -> BoolArray:
        """Lanes where the condition certainly holds."""
        return np.asarray(self.may_true & ~self.may_false)

    @property
    def false(self) -> BoolArray:
        """Lanes where it certainly fails."""
        return np.asarray(self.may_false & ~self.may_true)

    @property
    def maybe(self) -> BoolArray:
        """Lanes where it is undecided."""
        return np.asarray(self.may_true & self.may_false)


def compare(op: str, a: Interval, b: Interval) -> Bool3:
    """``a op b`` for ``< <= > >= == !=`` as a :class:`Bool3`."""
    if op == "<":
        return Bool3(np.asarray(a.lo < b.hi), np.asarray(a.hi >= b.lo))
    if op == "<=":
        return Bool3(np.asarray(a.lo <= b.hi), np.asarray(a.hi > b.lo))
    if op == ">":
        return compare("<", b, a)
    if op == ">=":
        return compare("<=", b, a)
    overlap = np.asarray((a.lo <= b.hi) & (b.lo <= a.hi))
    single = np.asarray((a.lo == a.hi) & (b.lo == b.hi) & (a.lo == b.lo))
    eq = Bool3(overlap, ~single)
    return eq if op == "==" else Bool3(eq.may_false, eq.may_true)


Value = Interval | Bool3
IFn = Callable[[Mapping[str, Interval]], tuple[Value, BoolArray]]


def _no_err(v: Value) -> BoolArray:
    ref = v.lo if isinstance(v, Interval) else v.may_true
    return np.zeros(np.shape(ref), dtype=bool)


def compile_interval(e: Expr) -> IFn:
    """Compile ``e`` to ``f(env) -> (value, err)`` over intervals.

    ``env`` maps every name ``e`` reads to an :class:`Interval`; ``value`` is an
    :class:`Interval` for numbers and a :class:`Bool3` for conditions; ``err``
    marks the lanes where a partial operation may fail.

    Examples
    --------
    >>> from baliza.rules.expr import parse_expr, Symbol
    >>> from baliza.rules.errors import Loc
    >>> g = compile_interval(parse_expr("x * x < 2", Loc("t", 1, 1), {"x": Symbol("x", "input")}))
    >>> v, err = g({"x": Interval.of([1.0, 1.4], [1.2, 1.5])})
    >>> v.true.tolist(), v.maybe.tolist(), err.tolist()
    ([True, False], [False, True], [False, False])
    """
    fn = _compile(e)

    def run(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return fn(env)

    return run


def _compile(e: Expr) -> IFn:  # noqa: C901 - one branch per node type
    if isinstance(e, Num):
        c = Interval.point(e.value)
        return lambda env: (c, _no_err(c))
    if isinstance(e, BoolLit):
        b = Bool3(np.asarray(e.value), np.asarray(not e.value))
        return lambda env: (b, _no_err(b))
    if isinstance(e, Name):
        if e.kind == "const":
            k = Interval.point(CONSTANTS[e.id])
            return lambda env: (k, _no_err(k))
        key = e.id

        def name(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
            v = env[key]
            return v, _no_err(v)

        return name
    if isinstance(e, Unary):
        f = _compile(e.operand)
        if e.op == "not":
            def not_(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
                v, err = f(env)
                assert isinstance(v, Bool3)
                return Bool3(v.may_false, v.may_true), err

            return not_

        def neg(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
            v, err = f(env)
            assert isinstance(v, Interval)
            return -v, err

        return neg
    if isinstance(e, Binary):
        return _binary(e)
    if isinstance(e, Compare):
        lf, rf = _compile(e.left), _compile(e.right)
        op = e.op

        def cmp(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
            a, ea = lf(env)
            b, eb = rf(env)
            assert isinstance(a, Interval) and isinstance(b, Interval)
            return compare(op, a, b), ea | eb

        return cmp
    if isinstance(e, BoolOp):
        fs = tuple(_compile(v) for v in e.values)
        is_and = e.op == "and"

        def boolop(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
            # the scalar backend short-circuits: a later operand is evaluated (and
            # may fail) only in lanes where the earlier ones may let it be reached
            v0, err = fs[0](env)
            assert isinstance(v0, Bool3)
            mt, mf = v0.may_true, v0.may_false
            for f in fs[1:]:
                v, ev = f(env)
                assert isinstance(v, Bool3)
                reach = mt if is_and else mf
                err = err | (ev & reach)
                if is_and:
                    mf = mf | (mt & v.may_false)
                    mt = mt & v.may_true
                else:
                    mt = mt | (mf & v.may_true)
                    mf = mf & v.may_false
            return Bool3(np.asarray(mt), np.asarray(mf)), np.asarray(err)

        return boolop
    if isinstance(e, Call):
        return _call(e)
    if isinstance(e, Cond):
        tf, bf, of = _compile(e.test), _compile(e.body), _compile(e.orelse)

        def cond(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
            t, et = tf(env)
            b, eb = bf(env)
            o, eo = of(env)
            assert isinstance(t, Bool3)
            err = et | (eb & t.may_true) | (eo & t.may_false)
            if isinstance(b, Interval) and isinstance(o, Interval):
                lo = np.where(t.true, b.lo, np.where(t.false, o.lo, np.minimum(b.lo, o.lo)))
                hi = np.where(t.true, b.hi, np.where(t.false, o.hi, np.maximum(b.hi, o.hi)))
                return Interval(np.asarray(lo), np.asarray(hi)), np.asarray(err)
            assert isinstance(b, Bool3) and isinstance(o, Bool3)
            mt = (t.may_true & b.may_true) | (t.may_false & o.may_true)
            mf = (t.may_true & b.may_false) | (t.may_false & o.may_false)
            return Bool3(np.asarray(mt), np.asarray(mf)), np.asarray(err)

        return cond
    raise TypeError(f"unknown expression node {type(e).__name__}")


def _binary(e: Binary) -> IFn:
    lf, rf = _compile(e.left), _compile(e.right)
    op = e.op
    if op == "**":
        assert isinstance(e.right, Num)
        n = e.right.value

        def pw(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
            a, ea = lf(env)
            assert isinstance(a, Interval)
            v, err = power(a, n)
            return v, ea | err

        return pw

    def binop(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
        a, ea = lf(env)
        b, eb = rf(env)
        assert isinstance(a, Interval) and isinstance(b, Interval)
        err = ea | eb
        if op == "+":
            return a + b, err
        if op == "-":
            return a - b, err
        if op == "*":
            return a * b, err
        q, ed = divide(a, b)
        return q, err | ed

    return binop


_UNARY_FN: dict[str, Callable[[Interval], Interval]] = {
    "abs": absolute, "sin": sin, "cos": cos, "tan": tan, "atan": atan,
}
_PARTIAL_FN: dict[str, Callable[[Interval], tuple[Interval, BoolArray]]] = {
    "sqrt": sqrt, "asin": asin, "acos": acos,
}


def _call(e: Call) -> IFn:
    args = tuple(_compile(a) for a in e.args)
    func = e.func

    def call(env: Mapping[str, Interval]) -> tuple[Value, BoolArray]:
        vals: list[Interval] = []
        err: BoolArray | None = None
        for a in args:
            v, ev = a(env)
            assert isinstance(v, Interval)
            vals.append(v)
            err = ev if err is None else err | ev
        assert err is not None
        if func in ("min", "max"):
            red = np.minimum if func == "min" else np.maximum
            lo, hi = vals[0].lo, vals[0].hi
            for v in vals[1:]:
                lo, hi = red(lo, v.lo), red(hi, v.hi)
            return Interval(np.asarray(lo), np.asarray(hi)), err
        if func == "atan2":
            return atan2(vals[0], vals[1]), err
        if func in _PARTIAL_FN:
            out, ef = _PARTIAL_FN[func](vals[0])
            return out, err | ef
        return _UNARY_FN[func](vals[0]), err

    return call


# -- narrowing by a guard ------------------------------------------------------------


def _over(top: Mapping[str, Interval], base: Mapping[str, Interval]
          ) -> Mapping[str, Interval]:
    """``{**base, **top}`` for reading (``top`` as it is now), without reading ``base``
    whole: an environment may compute its values on first read."""
    return ChainMap(dict(top), cast("MutableMapping[str, Interval]", base))


def _narrow(e: Expr, target: Interval, env: Mapping[str, Interval], names: set[str],
            out: dict[str, Interval], exact: bool = False) -> None:
    """Narrow the lane variables ``names`` in ``out`` so that ``e`` can lie in ``target``
    (backward propagation through ``+ - neg``; other nodes are left alone).

    ``exact``: ``target`` bounds the scalar value of ``e`` itself (``e`` is a side of
    the comparison, or its negation: no rounding lies between them), so a variable
    ``e`` is narrowed to ``target`` as it is. Below a ``+`` or ``-`` the scalar sum is
    rounded, and a slack covers that rounding.
    """
    if isinstance(e, Name):
        if e.id in names:
            cur = out.get(e.id, env[e.id])
            t_lo, t_hi = target.lo, target.hi
            if not exact:
                t_lo = t_lo - 1e-9 - 1e-12 * np.abs(t_lo)
                t_hi = t_hi + 1e-9 + 1e-12 * np.abs(t_hi)
            out[e.id] = Interval(np.asarray(np.maximum(cur.lo, t_lo)),
                                 np.asarray(np.minimum(cur.hi, t_hi)))
        return
    if isinstance(e, Unary) and e.op == "-":
        _narrow(e.operand, -target, env, names, out, exact)
        return
    if isinstance(e, Binary) and e.op in ("+", "-"):
        fl, fr = compile_interval(e.left), compile_interval(e.right)
        lv, _ = fl(env)
        rv, _ = fr(env)
        assert isinstance(lv, Interval) and isinstance(rv, Interval)
        if e.op == "+":
            _narrow(e.left, target - rv, env, names, out)
            _narrow(e.right, target - lv, env, names, out)
        else:
            _narrow(e.left, target + rv, env, names, out)
            _narrow(e.right, lv - target, env, names, out)


def narrow_guard(e: Expr, want: bool, env: Mapping[str, Interval], names: set[str]
                 ) -> dict[str, Interval]:
    """Intervals of the lane variables ``names`` narrowed by ``e`` being ``want``.

    Sound: every float assignment inside ``env`` under which the scalar backend
    gives ``e == want`` lies inside the result (comparisons are narrowed with a
    slack that covers the rounding of the scalar arithmetic).
    """
    out: dict[str, Interval] = {}
    if isinstance(e, Unary) and e.op == "not":
        return narrow_guard(e.operand, not want, env, names)
    if isinstance(e, BoolOp):
        if (e.op == "and") == want:  # all of them hold (and/true) or fail (or/false)
            for v in e.values:
                sub = narrow_guard(v, want, _over(out, env), names)
                out.update(sub)
        return out
    if not isinstance(e, Compare) or e.op in ("==", "!="):
        return out
    op = e.op if want else {"<": ">=", "<=": ">", ">": "<=", ">=": "<"}[e.op]
    fl, fr = compile_interval(e.left), compile_interval(e.right)
    lv, _ = fl(env)
    rv, _ = fr(env)
    assert isinstance(lv, Interval) and isinstance(rv, Interval)
    shape = np.broadcast(lv.lo, rv.lo).shape
    inf = np.full(shape, np.inf)

    def full(a: Any) -> FloatArray:
        return np.broadcast_to(np.asarray(a, dtype=float), shape).copy()

    # the scalar backend compares the two sides' floats exactly, and lv/rv enclose them
    if op in ("<", "<="):   # left <= right
        _narrow(e.left, Interval(-inf, full(rv.hi)), env, names, out, exact=True)
        _narrow(e.right, Interval(full(lv.lo), inf), _over(out, env), names, out,
                exact=True)
    else:                   # left >= right
        _narrow(e.left, Interval(full(rv.lo), inf), env, names, out, exact=True)
        _narrow(e.right, Interval(-inf, full(lv.hi)), _over(out, env), names, out,
                exact=True)
    return out
