"""The interval backend encloses the scalar backend: every float point inside the
input boxes evaluates inside the enclosure (or, for a condition, to a value the
enclosure allows); where the scalar backend fails, the error mask is set."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.rules import bundled_tables, load, load_text
from baliza.rules.errors import Loc, RuleError, RuleErrors
from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.expr import Expr, Symbol, parse_expr
from baliza.rules.interval import Bool3, Interval, compile_interval
from baliza.rules.model import METRICS, Table
from baliza.rules.mutate import mutants

#: a plausible magnitude per name, so that the boxes hit the interesting regions
SCALE = {"heading": 3.0, "phi0": 3.0, "heading_error": 0.5}


def _expressions(table: Table) -> list[Expr]:
    out: list[Expr] = []
    for tr in table.transitions:
        out.append(tr.guard)
        out.extend(a.expr for a in tr.assignments)
    for s in table.states:
        out.extend(s.outputs.values())
    out.extend(c.expr for c in table.acceptance)
    out.extend(i.expr for i in table.invariants)
    return out


def _tables() -> list[Table]:
    tables = [load(name) for name in sorted(bundled_tables())]
    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    for m in mutants(text, n=12, seed=3):
        try:
            tables.append(load_text(m.text, "mutant.yaml"))
        except (RuleError, RuleErrors):
            continue
    return tables


EXPRS: list[tuple[Table, Expr]] = [(t, e) for t in _tables() for e in _expressions(t)]


def _one(v: Interval | Bool3, err: np.ndarray) -> tuple[Interval | Bool3, np.ndarray]:
    """One lane, whatever the broadcast shape (a constant expression is 0-d)."""
    def one(a: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(a), (1,))

    if isinstance(v, Bool3):
        return Bool3(one(v.may_true), one(v.may_false)), one(err)
    return Interval(one(v.lo), one(v.hi)), one(err)


def _check(table: Table, e: Expr, centres: list[float], widths: list[float],
           fracs: list[float]) -> None:
    names = sorted(e.names() - set(table.constants) - {"pi", "deg"})
    env_iv: dict[str, Interval] = {k: Interval.point(v) for k, v in table.constants.items()}
    env_pt: dict[str, float] = dict(table.constants)
    for i, name in enumerate(names):
        scale = SCALE.get(name, 1000.0 if name not in METRICS else 300.0)
        c = centres[i % len(centres)] * scale
        w = widths[i % len(widths)] * scale
        lo, hi = c - w, c + w
        env_iv[name] = Interval.of(np.array([lo]), np.array([hi]))
        env_pt[name] = min(max(lo + fracs[i % len(fracs)] * (hi - lo), lo), hi)
    enclosure, err = _one(*compile_interval(e)(env_iv))
    try:
        value = compile_scalar(e)(env_pt)
    except EvalError:
        assert bool(err[0]), f"{e}: the scalar backend fails at {env_pt} but err is not set"
        return
    if isinstance(enclosure, Bool3):
        if value:
            assert bool(enclosure.may_true[0]), f"{e} is true at {env_pt}"
        else:
            assert bool(enclosure.may_false[0]), f"{e} is false at {env_pt}"
    else:
        v = float(value)
        if math.isnan(v):
            return
        assert float(enclosure.lo[0]) <= v <= float(enclosure.hi[0]), \
            f"{e} = {v!r} at {env_pt} outside [{enclosure.lo[0]!r}, {enclosure.hi[0]!r}]"


@pytest.mark.parametrize("k", range(0, len(EXPRS), max(1, len(EXPRS) // 40)))
@settings(max_examples=25, deadline=None)
@given(centres=st.lists(st.floats(-1.5, 1.5), min_size=1, max_size=4),
       widths=st.lists(st.floats(0.0, 0.5), min_size=1, max_size=4),
       fracs=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=4))
def test_points_inside_evaluate_inside(k: int, centres: list[float], widths: list[float],
                                       fracs: list[float]) -> None:
    table, e = EXPRS[k]
    _check(table, e, centres, widths, fracs)


SYMS = {n: Symbol(n, "input") for n in ("x", "y")}
FUNCS = ["x + y", "x - y", "x * y", "x / y", "x ** 2", "x ** 3", "x ** 0.5", "sqrt(x)",
         "sin(x)", "cos(x)", "tan(x)", "asin(x)", "acos(x)", "atan(x)", "atan2(y, x)",
         "abs(x)", "min(x, y)", "max(x, y)", "x if y > 0 else -x", "x < y and y <= 2",
         "not (x >= y) or x == y", "x != y"]


@pytest.mark.parametrize("text", FUNCS)
@settings(max_examples=60, deadline=None)
@given(a=st.floats(-8, 8), b=st.floats(-8, 8), wa=st.floats(0, 4), wb=st.floats(0, 4),
       fa=st.floats(0, 1), fb=st.floats(0, 1))
def test_every_operation_is_sound(text: str, a: float, b: float, wa: float, wb: float,
                                  fa: float, fb: float) -> None:
    e = parse_expr(text, Loc("t", 1, 1), SYMS)
    env = {"x": Interval.of(np.array([a]), np.array([a + wa])),
           "y": Interval.of(np.array([b]), np.array([b + wb]))}
    pt = {"x": min(a + fa * wa, a + wa), "y": min(b + fb * wb, b + wb)}
    enclosure, err = _one(*compile_interval(e)(env))
    try:
        value = compile_scalar(e)(pt)
    except EvalError:
        assert bool(err[0])
        return
    if isinstance(enclosure, Bool3):
        assert bool(enclosure.may_true[0] if value else enclosure.may_false[0])
    else:
        assert float(enclosure.lo[0]) <= float(value) <= float(enclosure.hi[0])


def test_decided_where_the_box_is_clear() -> None:
    """The enclosure is not trivially 'maybe': a box away from the threshold decides."""
    e = parse_expr("x * x < 2", Loc("t", 1, 1), SYMS)
    v, err = compile_interval(e)({"x": Interval.of(np.array([0.0, 1.5, 1.0]),
                                                   np.array([1.0, 2.0, 1.5]))})
    assert isinstance(v, Bool3)
    assert v.true.tolist() == [True, False, False]
    assert v.false.tolist() == [False, True, False]
    assert v.maybe.tolist() == [False, False, True]
    assert not err.any()
