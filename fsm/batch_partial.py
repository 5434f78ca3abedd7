"""Partial operations of the batch kernel: where the scalar backend would raise.

:func:`compile_failure` compiles an expression to the lanes in which
:func:`rules.evaluate.compile_scalar` would raise (see *Partial operations* in
:mod:`fsm.batch`); :func:`fold_constants` folds the constant sub-expressions
the kernel would otherwise evaluate every tick.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from baliza.rules.evaluate import compile_numpy
from baliza.rules.expr import Binary, BoolLit, BoolOp, Call, Compare, Cond, Expr, Name, Num, Unary

Env = Mapping[str, Any]

_PARTIAL_FUNCS = frozenset({"sqrt", "asin", "acos", "tan"})


# ----------------------------------------------------------------- partiality
def can_fail(e: Expr) -> bool:
    """Whether ``e`` contains an operation the scalar backend may raise on."""
    for n in e.walk():
        if isinstance(n, Binary) and n.op in ("/", "**"):
            return True
        if isinstance(n, Call) and n.func in _PARTIAL_FUNCS:
            return True
    return False


def _false(env: Env) -> Any:
    return False


def _truthy(v: Any) -> Any:
    return np.asarray(v, dtype=bool)


def compile_failure(e: Expr) -> Callable[[Env], Any]:
    """Compile ``e`` to ``f(env) -> mask``: where :func:`~rules.evaluate.compile_scalar` raises.

    The mask is True in the lanes in which the scalar evaluation of ``e`` on
    the same values would raise :class:`~rules.evaluate.EvalError` (a
    partial operation), following the scalar evaluation order: ``and``/``or``
    stop at the first deciding operand and a conditional evaluates one
    branch. Values of sub-expressions come from
    :func:`rules.evaluate.compile_numpy` (partial results are NaN there).
    Inputs are assumed finite (the kernel never evaluates a guard that reads
    an input without a reading).
    """
    if not can_fail(e):
        return _false
    if isinstance(e, (Num, BoolLit, Name)):
        return _false
    if isinstance(e, Unary):
        return compile_failure(e.operand)
    if isinstance(e, Binary):
        return _failure_binary(e)
    if isinstance(e, Compare):
        fl, fr = compile_failure(e.left), compile_failure(e.right)
        return lambda env: fl(env) | fr(env)
    if isinstance(e, BoolOp):
        return _failure_boolop(e)
    if isinstance(e, Call):
        return _failure_call(e)
    if isinstance(e, Cond):
        return _failure_cond(e)
    raise TypeError(f"unknown expression node {type(e).__name__}")


def _failure_binary(e: Binary) -> Callable[[Env], Any]:
    """:func:`compile_failure` of ``/`` (a zero divisor), ``**`` (overflow) and the rest."""
    fl, fr = compile_failure(e.left), compile_failure(e.right)
    if e.op == "/":
        rv = compile_numpy(e.right)

        def div(env: Env) -> Any:
            return fl(env) | fr(env) | (np.asarray(rv(env), dtype=float) == 0.0)

        return div
    if e.op == "**":
        lv, rvv, whole = compile_numpy(e.left), compile_numpy(e.right), compile_numpy(e)

        def power(env: Env) -> Any:
            ok_in = np.isfinite(lv(env)) & np.isfinite(rvv(env))
            return fl(env) | fr(env) | (ok_in & ~np.isfinite(whole(env)))

        return power
    return lambda env: fl(env) | fr(env)


def _failure_boolop(e: BoolOp) -> Callable[[Env], Any]:
    """:func:`compile_failure` of ``and``/``or``: an operand fails only where it is reached."""
    parts = tuple((compile_failure(v), compile_numpy(v)) for v in e.values)
    is_and = e.op == "and"

    def boolop(env: Env) -> Any:
        failed: Any = False
        alive: Any = True  # the scalar evaluation reaches this operand
        for fail, value in parts:
            failed = failed | (alive & fail(env))
            t = _truthy(value(env))
            alive = alive & (t if is_and else ~t)
        return failed

    return boolop


def _failure_call(e: Call) -> Callable[[Env], Any]:
    """:func:`compile_failure` of a call: its arguments, and a partial function's NaN."""
    fargs = tuple(compile_failure(a) for a in e.args)
    whole = compile_numpy(e)
    vals = tuple(compile_numpy(a) for a in e.args)
    partial = e.func in _PARTIAL_FUNCS

    def call(env: Env) -> Any:
        failed: Any = False
        for f in fargs:
            failed = failed | f(env)
        if partial:
            ok_in: Any = True
            for v in vals:
                ok_in = ok_in & ~np.isnan(v(env))
            failed = failed | (ok_in & np.isnan(whole(env)))
        return failed

    return call


def _failure_cond(e: Cond) -> Callable[[Env], Any]:
    """:func:`compile_failure` of ``a if c else b``: the test and the branch taken."""
    ft, fb, fo = (compile_failure(x) for x in (e.test, e.body, e.orelse))
    tv = compile_numpy(e.test)

    def cond(env: Env) -> Any:
        t = _truthy(tv(env))
        return ft(env) | (t & fb(env)) | (~t & fo(env))

    return cond


def fold_constants(e: Expr, constants: Mapping[str, float]) -> Expr:
    """``e`` with every sub-expression that reads only constants replaced by its value.

    Only sub-expressions whose evaluation does not fail are folded, and their
    value is computed by :func:`rules.evaluate.compile_numpy` on the same
    scalars the kernel would pass every tick, so the folded expression gives
    bit-identical results (and the same failures, see :func:`compile_failure`).
    """
    if isinstance(e, (Num, BoolLit)):
        return e
    if isinstance(e, Name):
        if e.kind != "const" and e.id in constants and e.kind not in ("input", "register"):
            return Num(e.loc, float(constants[e.id]))
        return e
    if isinstance(e, Unary):
        new: Expr = replace(e, operand=fold_constants(e.operand, constants))
    elif isinstance(e, (Binary, Compare)):
        new = replace(e, left=fold_constants(e.left, constants),
                      right=fold_constants(e.right, constants))
    elif isinstance(e, BoolOp):
        new = replace(e, values=tuple(fold_constants(v, constants) for v in e.values))
    elif isinstance(e, Call):
        new = replace(e, args=tuple(fold_constants(a, constants) for a in e.args))
    elif isinstance(e, Cond):
        new = replace(e, test=fold_constants(e.test, constants),
                      body=fold_constants(e.body, constants),
                      orelse=fold_constants(e.orelse, constants))
    else:
        raise TypeError(f"unknown expression node {type(e).__name__}")
    if any(not (isinstance(n, (Num, BoolLit)) or (isinstance(n, Name) and n.kind == "const"))
           for n in new.walk() if not n.children()):
        return new
    if isinstance(new, (BoolOp, Cond)):
        return new  # keep the boolean structure (no speed to gain)
    with np.errstate(all="ignore"):
        if bool(compile_failure(new)({})):
            return new  # the failure is the kernel's to report
        val = compile_numpy(new)({})
    if new.type == "bool":
        return BoolLit(e.loc, bool(val))
    return Num(e.loc, float(val))
