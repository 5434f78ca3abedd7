"""A hypothesis state machine drives the engine with random readings.

It is compared, tick by tick, with a tiny interpreter written here over the
same loaded model (the expression trees of :mod:`rules.expr`), which shares no
code with :mod:`fsm` or :mod:`rules.evaluate`. The invariants:

* at most one transition fires per tick, and it leaves the previous state;
* its guard was true and no reading it needs was missing;
* no earlier transition of that state (file order = priority) was enabled;
* when none fires, no transition of the state was enabled;
* registers follow the assignments in order; outputs are the expressions of
  the new state over the new registers.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from baliza.fsm import ControllerError, TableController
from baliza.rules import Table, load
from baliza.rules import expr as X

TABLE = load("paper")


class Partial(ArithmeticError):
    """A partial operation in the reference interpreter."""


_FUNCS: dict[str, Any] = {
    "abs": abs, "min": min, "max": max, "sqrt": math.sqrt, "sin": math.sin, "cos": math.cos,
    "tan": math.tan, "asin": math.asin, "acos": math.acos, "atan": math.atan,
    "atan2": math.atan2,
}


def ev(e: X.Expr, env: dict[str, float]) -> Any:
    try:
        if isinstance(e, (X.Num, X.BoolLit)):
            return e.value
        if isinstance(e, X.Name):
            return {"pi": math.pi, "deg": math.pi / 180}[e.id] if e.kind == "const" else env[e.id]
        if isinstance(e, X.Unary):
            v = ev(e.operand, env)
            return (not v) if e.op == "not" else -v
        if isinstance(e, X.Binary):
            a, b = ev(e.left, env), ev(e.right, env)
            if e.op == "+":
                return a + b
            if e.op == "-":
                return a - b
            if e.op == "*":
                return a * b
            if e.op == "/":
                return a / b
            return math.pow(a, b)
        if isinstance(e, X.Compare):
            a, b = ev(e.left, env), ev(e.right, env)
            return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b, "==": a == b,
                    "!=": a != b}[e.op]
        if isinstance(e, X.BoolOp):
            if e.op == "and":
                return all(ev(v, env) for v in e.values)
            return any(ev(v, env) for v in e.values)
        if isinstance(e, X.Call):
            return _FUNCS[e.func](*(ev(a, env) for a in e.args))
        if isinstance(e, X.Cond):
            return ev(e.body, env) if ev(e.test, env) else ev(e.orelse, env)
    except (ZeroDivisionError, ValueError, OverflowError) as exc:
        raise Partial(str(exc)) from None
    raise TypeError(type(e))


def reference_step(table: Table, state: str, regs: dict[str, float],
                   readings: dict[str, float]) -> tuple[str | None, str, dict[str, float],
                                                        dict[str, float], list[bool]]:
    """One tick by the documented semantics; also returns the enabled flags in order."""
    consts = {c.name: c.value for c in table.constants_decl}
    missing = {i.name for i in table.inputs if not i.lo <= readings[i.name] <= i.hi}
    env = {**consts, **regs, **readings}
    enabled: list[bool] = []
    fired, target, new_regs = None, state, dict(regs)
    for t in [t for t in table.transitions if t.source == state]:
        reads = t.guard.names() | {n for a in t.assignments for n in a.expr.names()}
        ok = not (reads & missing) and bool(ev(t.guard, env))
        enabled.append(ok)
        if ok:
            local = dict(env)
            for a in t.assignments:
                local[a.register] = float(ev(a.expr, local))
                new_regs[a.register] = local[a.register]
            env, fired, target = local, t.id, t.target
            break
    st_ = next(s for s in table.states if s.name == target)
    outs = {o: float(ev(st_.outputs[o], env)) for o in ("speed", "steer")}
    return fired, target, new_regs, outs, enabled


def _value(lo: float, hi: float, interesting: list[float]) -> st.SearchStrategy[float]:
    return st.one_of(
        st.sampled_from(interesting),
        st.floats(lo - 10, hi + 10, allow_nan=False),
        st.just(float("nan")),
    )


SCANNER = [19.0, 20.0, 48.0, 100.0, 140.0, 150.0, 200.0, 299.0, 300.0, 1500.0, 4000.0, 4001.0]
READINGS = st.fixed_dictionaries({
    **{name: _value(20.0, 4000.0, SCANNER) for name in ("SF1", "SF2", "SF3", "SR1", "SR2", "SR3")},
    "heading": _value(-math.pi, math.pi, [0.0, 0.5, 0.75, 1.0, -0.2]),
    "odometer": _value(-1e6, 1e6, [0.0, 0.0, 100.0, 700.0, 800.0, 800.0, 900.0, 2000.0]),
})


class EngineVsReference(RuleBasedStateMachine):
    @initialize()
    def start(self) -> None:
        self.ctl = TableController(TABLE)
        self.state = TABLE.initial.name
        self.regs = dict(TABLE.initial_registers)
        self.dead = False
        self.ticks = 0

    @precondition(lambda self: not self.dead)
    @rule(readings=READINGS)
    def tick(self, readings: dict[str, float]) -> None:
        try:
            fired, target, regs, outs, enabled = reference_step(
                TABLE, self.state, self.regs, readings)
        except Partial:
            with pytest.raises(ControllerError):
                self.ctl.step(readings)
            self.dead = True
            return
        r = self.ctl.step(readings)
        assert r.source == self.state
        assert r.transition == fired
        assert r.state == target
        if fired is not None:
            t = TABLE.transition(fired)
            assert t.source == self.state and t.target == r.state
            assert enabled[-1] and not any(enabled[:-1])   # first enabled in file order
        else:
            assert not any(enabled)
            assert r.state == self.state
        assert r.registers == regs
        assert (r.speed, r.steer) == (outs["speed"], outs["steer"])
        self.state, self.regs = r.state, regs
        self.ticks += 1

    @precondition(lambda self: not self.dead)
    @rule()
    def reset(self) -> None:
        self.ctl.reset()
        self.state, self.regs = TABLE.initial.name, dict(TABLE.initial_registers)
        assert self.ctl.trace == []

    @invariant()
    def engine_agrees_on_state(self) -> None:
        if not self.dead:
            assert self.ctl.state == self.state
            assert self.ctl.registers == self.regs
            assert len(self.ctl.trace) <= self.ticks
            assert self.ctl.finished == (self.state == "PARKED")


EngineVsReference.TestCase.settings = settings(
    max_examples=100, stateful_step_count=40, deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
test_engine_matches_reference_interpreter = EngineVsReference.TestCase


def test_random_readings_reach_the_final_state() -> None:
    """The reference interpreter itself is exercised beyond SEARCH (sanity of the oracle)."""
    seq = [
        {"SF1": 1500.0, "odometer": 0.0}, {"SF1": 100.0, "odometer": 900.0},
        {"SR1": 200.0, "heading": 0.0}, {}, {"heading": 0.71}, {"SR3": 40.0},
        {"SF3": 100.0, "SR3": 95.0},
    ]
    base = {"SF1": 100.0, "SF2": 100.0, "SF3": 4000.0, "SR1": 100.0, "SR2": 100.0,
            "SR3": 900.0, "heading": 0.0, "odometer": 900.0}
    state, regs = TABLE.initial.name, dict(TABLE.initial_registers)
    fired_ids = []
    for change in seq:
        fired, state, regs, _, _ = reference_step(TABLE, state, regs, {**base, **change})
        fired_ids.append(fired)
    assert state == "PARKED"
    assert fired_ids == ["S1.gap-start", "S1.gap-found", "S2.stop", "S3.go", "S3.at-M",
                         "S4.near-rear", "S5.centred"]
