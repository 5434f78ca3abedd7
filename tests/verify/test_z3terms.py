"""The z3 backend: exact eliminations, obligations under short-circuit, sound lemmas."""

from __future__ import annotations

import math

import z3
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.rules import load
from baliza.rules.errors import Loc
from baliza.rules.expr import Symbol, parse_expr
from baliza.verify.solver.encode import Ctx
from baliza.verify.solver.numerals import to_float

TABLE = load("paper")
SCOPE = {"x": Symbol("x", "input"), "y": Symbol("y", "input")}


def _e(text: str):
    return parse_expr(text, Loc("t", 1, 1), SCOPE)


def test_sqrt_exact_and_obligation() -> None:
    ctx = Ctx(TABLE)
    x = z3.Real("x", ctx.z3ctx)
    q = ctx.num(_e("sqrt(x)"), {"x": x})
    s = z3.Solver(ctx=ctx.z3ctx)
    s.add(*ctx.side, x == 2)
    assert s.check() == z3.sat
    assert abs(to_float(s.model().eval(q)) - math.sqrt(2)) < 1e-12
    [ob] = ctx.obligations
    s2 = z3.Solver(ctx=ctx.z3ctx)
    s2.add(*ctx.side, ob.when, z3.Not(ob.ok))
    assert s2.check() == z3.sat          # x < 0 is possible: the obligation can fail


def test_short_circuit_guards_the_obligation() -> None:
    ctx = Ctx(TABLE)
    x = z3.Real("x", ctx.z3ctx)
    ctx.bool(_e("x > 1 and 1 / (x - 1) > 0"), {"x": x})
    [ob] = ctx.obligations
    s = z3.Solver(ctx=ctx.z3ctx)
    s.add(*ctx.side, ob.when, z3.Not(ob.ok))
    assert s.check() == z3.unsat          # the division is only evaluated when x > 1


def test_unevaluated_sqrt_does_not_constrain() -> None:
    ctx = Ctx(TABLE)
    x = z3.Real("x", ctx.z3ctx)
    g = ctx.bool(_e("x < 0 or sqrt(x) > 1"), {"x": x})
    s = z3.Solver(ctx=ctx.z3ctx)
    s.add(*ctx.side, g, x == -5)
    assert s.check() == z3.sat


def test_atan_inverse_lemma_proves_the_steer_limit() -> None:
    ctx = Ctx(TABLE)
    r = z3.Real("R", ctx.z3ctx)
    steer = ctx.num(parse_expr("atan(l / R)", Loc("t", 1, 1), {"R": Symbol("R", "register"),
                                                                 "l": Symbol("l", "param")}),
                    {"R": r})
    r_min, theta_max = ctx.const("R_min"), ctx.const("theta_max")
    s = z3.Solver(ctx=ctx.z3ctx)
    s.add(*ctx.side, r >= r_min, steer > theta_max)
    assert s.check() == z3.unsat


@settings(max_examples=40, deadline=None)
@given(st.floats(-50, 50, allow_nan=False), st.sampled_from(["atan", "sin", "cos", "tan"]))
def test_lemmas_admit_the_true_value(v: float, f: str) -> None:
    """Soundness: the side conditions never exclude the real function value."""
    if f == "tan" and abs(math.cos(v)) < 1e-3:
        return
    ctx = Ctx(TABLE)
    x = z3.Real("x", ctx.z3ctx)
    y = ctx.num(_e(f"{f}(x)"), {"x": x})
    true = getattr(math, f)(v)
    s = z3.Solver(ctx=ctx.z3ctx)
    tol = 1e-9 * max(1.0, abs(true))
    s.add(*ctx.side, x == v, y >= true - tol, y <= true + tol)
    assert s.check() == z3.sat


def test_exact_trig_mode_keeps_angles_as_sine_and_cosine() -> None:
    """The same translator with ``exact_trig`` (the geometry's mode): ``sin(asin(x))``
    is ``x`` itself and ``cos(asin(x))`` the root of ``1 - x*x``, no abstraction; the
    domain of ``asin`` is a validity condition."""
    ctx = Ctx(TABLE, "t.", exact_trig=True)
    x = z3.Real("x", ctx.z3ctx)
    assert ctx.num(_e("sin(asin(x))"), {"x": x}).eq(x)
    c = ctx.num(_e("cos(asin(x))"), {"x": x})
    assert ctx.valid and all("asin" in what for what, _ in ctx.valid)
    zc = ctx.z3ctx
    s = z3.Solver(ctx=zc)
    s.add(*ctx.side_defined, *[dom for _, dom in ctx.valid], x == z3.RealVal("3/5", zc),
          c != z3.RealVal("4/5", zc))
    assert s.check() == z3.unsat
    assert not ctx.abstractions and not ctx.obligations
