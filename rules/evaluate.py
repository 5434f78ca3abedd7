"""Expression backends for plain floats and numpy arrays.

Both compile the parsed tree (:mod:`rules.expr`) into nested closures once, so
evaluation never re-walks the tree and never calls ``eval``.

* :func:`compile_scalar` -- plain Python floats with :mod:`math`; partial
  operations (division by zero, ``sqrt`` of a negative, ``asin`` outside
  [-1, 1]) raise :class:`EvalError` naming the sub-expression and its location.
  This is the arithmetic in which every verdict's witness is replayed.
* :func:`compile_numpy` -- the same expression over numpy arrays (one lane per
  vehicle); partial operations give NaN in their lane, never an exception.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from baliza.rules.errors import Loc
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

Env = Mapping[str, Any]
Fn = Callable[[Env], Any]


class EvalError(ArithmeticError):
    """A partial operation failed while evaluating an expression on concrete values."""

    def __init__(self, message: str, loc: Loc, expr: Expr) -> None:
        super().__init__(f"{loc}: {message} in '{expr}'")
        self.message = message
        self.loc = loc
        self.expr = expr


_CMP = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
}


def _checked(name: str, fn: Callable[..., float], e: Expr) -> Callable[..., float]:
    def call(*args: float) -> float:
        try:
            return fn(*args)
        except (ValueError, OverflowError, ZeroDivisionError):
            shown = ", ".join(repr(a) for a in args)
            raise EvalError(f"{name}({shown}) is undefined", e.loc, e) from None

    return call


_SCALAR_FUNCS: dict[str, Callable[..., float]] = {
    "abs": abs,
    "min": min,
    "max": max,
    "sqrt": math.sqrt,
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "asin": math.asin,
    "acos": math.acos,
    "atan": math.atan,
    "atan2": math.atan2,
}


def compile_scalar(e: Expr) -> Fn:
    """Compile ``e`` to ``f(env) -> float | bool`` over plain floats.

    ``env`` maps every name the expression reads (constants ``pi``/``deg`` are
    built in).

    Examples
    --------
    >>> from baliza.rules.expr import parse_expr, Symbol
    >>> from baliza.rules.errors import Loc
    >>> f = compile_scalar(parse_expr("sqrt(x) + 1", Loc("t", 1, 1), {"x": Symbol("x", "input")}))
    >>> f({"x": 4.0})
    3.0
    """
    if isinstance(e, Num):
        v = e.value
        return lambda env: v
    if isinstance(e, BoolLit):
        b = e.value
        return lambda env: b
    if isinstance(e, Name):
        if e.kind == "const":
            c = CONSTANTS[e.id]
            return lambda env: c
        key = e.id
        return lambda env: env[key]
    if isinstance(e, Unary):
        f = compile_scalar(e.operand)
        if e.op == "not":
            return lambda env: not f(env)
        return lambda env: -f(env)
    if isinstance(e, Binary):
        lf, rf = compile_scalar(e.left), compile_scalar(e.right)
        if e.op == "+":
            return lambda env: lf(env) + rf(env)
        if e.op == "-":
            return lambda env: lf(env) - rf(env)
        if e.op == "*":
            return lambda env: lf(env) * rf(env)
        if e.op == "/":
            div = _checked("divide", operator.truediv, e)
            return lambda env: div(lf(env), rf(env))
        power = _checked("power", math.pow, e)
        return lambda env: power(lf(env), rf(env))
    if isinstance(e, Compare):
        lf, rf = compile_scalar(e.left), compile_scalar(e.right)
        op = _CMP[e.op]
        return lambda env: op(lf(env), rf(env))
    if isinstance(e, BoolOp):
        fs = tuple(compile_scalar(v) for v in e.values)
        if e.op == "and":
            return lambda env: all(f(env) for f in fs)
        return lambda env: any(f(env) for f in fs)
    if isinstance(e, Call):
        fn = _checked(e.func, _SCALAR_FUNCS[e.func], e)
        args = tuple(compile_scalar(a) for a in e.args)
        if len(args) == 1:
            a0 = args[0]
            return lambda env: fn(a0(env))
        return lambda env: fn(*(a(env) for a in args))
    if isinstance(e, Cond):
        tf, bf, of = compile_scalar(e.test), compile_scalar(e.body), compile_scalar(e.orelse)
        return lambda env: bf(env) if tf(env) else of(env)
    raise TypeError(f"unknown expression node {type(e).__name__}")


_NP_FUNCS: dict[str, Callable[..., Any]] = {
    "abs": np.abs,
    "sqrt": np.sqrt,
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "asin": np.arcsin,
    "acos": np.arccos,
    "atan": np.arctan,
    "atan2": np.arctan2,
}

_NP_CMP = {
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
    "==": np.equal,
    "!=": np.not_equal,
}


def _np_guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    def call(*args: Any) -> Any:
        with np.errstate(all="ignore"):
            return fn(*args)

    return call


def compile_numpy(e: Expr) -> Fn:
    """Compile ``e`` to ``f(env) -> ndarray`` over arrays (one lane per vehicle).

    Partial operations yield NaN (never an exception); boolean results are
    boolean arrays. Scalars in ``env`` broadcast.
    """
    if isinstance(e, Num):
        v = e.value
        return lambda env: v
    if isinstance(e, BoolLit):
        b = e.value
        return lambda env: b
    if isinstance(e, Name):
        if e.kind == "const":
            c = CONSTANTS[e.id]
            return lambda env: c
        key = e.id
        return lambda env: env[key]
    if isinstance(e, Unary):
        f = compile_numpy(e.operand)
        if e.op == "not":
            return lambda env: np.logical_not(f(env))
        return lambda env: np.negative(f(env))
    if isinstance(e, Binary):
        lf, rf = compile_numpy(e.left), compile_numpy(e.right)
        ufunc = {
            "+": np.add,
            "-": np.subtract,
            "*": np.multiply,
            "/": np.divide,
            "**": np.power,
        }[e.op]
        g = _np_guarded(ufunc)
        if e.op == "/":
            def div(env: Env) -> Any:
                num, den = np.asarray(lf(env), dtype=float), np.asarray(rf(env), dtype=float)
                out = g(num, den)
                return np.where(den == 0.0, np.nan, out)

            return div
        if e.op == "**":
            return lambda env: g(np.asarray(lf(env), dtype=float), rf(env))
        return lambda env: g(lf(env), rf(env))
    if isinstance(e, Compare):
        lf, rf = compile_numpy(e.left), compile_numpy(e.right)
        cmp = _np_guarded(_NP_CMP[e.op])
        return lambda env: cmp(lf(env), rf(env))
    if isinstance(e, BoolOp):
        fs = tuple(compile_numpy(v) for v in e.values)
        red = np.logical_and if e.op == "and" else np.logical_or

        def boolop(env: Env) -> Any:
            acc = fs[0](env)
            for f in fs[1:]:
                acc = red(acc, f(env))
            return acc

        return boolop
    if isinstance(e, Call):
        args = tuple(compile_numpy(a) for a in e.args)
        if e.func in ("min", "max"):
            red2 = np.minimum if e.func == "min" else np.maximum

            def minmax(env: Env) -> Any:
                acc = args[0](env)
                for a in args[1:]:
                    acc = red2(acc, a(env))
                return acc

            return minmax
        fn = _np_guarded(_NP_FUNCS[e.func])
        return lambda env: fn(*(a(env) for a in args))
    if isinstance(e, Cond):
        tf, bf, of = compile_numpy(e.test), compile_numpy(e.body), compile_numpy(e.orelse)
        return lambda env: np.where(tf(env), bf(env), of(env))
    raise TypeError(f"unknown expression node {type(e).__name__}")


def evaluate(e: Expr, env: Env) -> Any:
    """Evaluate ``e`` once over plain floats (compiles, then calls)."""
    return compile_scalar(e)(env)
