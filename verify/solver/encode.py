"""Rule expressions as z3 terms: exact where possible, soundly abstracted otherwise.

A :class:`Ctx` compiles :class:`rules.expr.Expr` trees into z3 ``Real``/``Bool``
terms for one family of queries. Besides the term it records

* **side conditions** (:attr:`Ctx.side`): facts that hold for every value of the
  fresh variables it introduced (definitions of ``sqrt`` roots, range and
  monotonicity lemmas of trigonometric functions, enclosures of constants).
  Every query built from the context must assert them; they never exclude a
  behaviour of the real-valued semantics.
* **partial-operation obligations** (:attr:`Ctx.obligations`): for every
  division, ``sqrt``, ``** 0.5``, ``asin`` and ``acos``, the condition under
  which the engine evaluates it (short-circuit ``and``/``or`` and ``if``/``else``
  are followed exactly, as :func:`rules.evaluate.compile_scalar` does) and the
  condition that makes it defined (``den != 0``, ``x >= 0``, ``-1 <= x <= 1``).
* **abstractions** (:attr:`Ctx.abstractions`): which functions were replaced by
  a constrained fresh variable. A satisfying model of a query that used an
  abstraction may be spurious, so a witness is only ever reported after a
  concrete replay with :func:`rules.evaluate.compile_scalar` (every witness is
  replayed anyway, abstracted or not).

Encodings
---------
``x / y``
    z3's total division; obligation ``y != 0`` (where it is evaluated).
``sqrt(x)``, ``x ** 0.5``
    eliminated **exactly**: a fresh ``q`` with ``x >= 0 -> (q >= 0 and q*q == x)``
    (the implication keeps branches that are not evaluated unconstrained);
    obligation ``x >= 0``.
``abs``, ``min``, ``max``, ``a if c else b``
    ``If`` terms (exact).
``sin cos tan asin acos atan atan2``
    a fresh variable with sound lemmas: ranges (``atan`` in (-pi/2, pi/2),
    ``asin`` in [-pi/2, pi/2] ...), sign (``sign atan x = sign x``), magnitude
    (``|atan x| <= |x|``, ``|asin x| >= |x|``, ``|sin x| <= |x|``), functional
    consistency and monotonicity between every two applications of the same
    function, and inverse lemmas between ``atan``/``tan``, ``asin``/``sin`` and
    ``acos``/``cos`` applications (``x <= tan t -> atan x <= t`` for ``t`` in
    (-pi/2, pi/2)). When the argument is a constant, the value is also enclosed
    in ``[v - delta, v + delta]`` around the float value ``v`` with a relative
    ``delta`` of :data:`ENCLOSURE_REL` -- this assumes the C library's result and
    the float rounding of the argument are within that bound (an approximation,
    recorded in :attr:`Ctx.abstractions`).
``pi``
    a variable enclosed between two 18-digit rationals around pi (sound).
constants (vehicle, params, derived)
    a rational equal to the float value when the defining expression is
    rational arithmetic on literals; otherwise a variable equal to its
    (compiled) definition and enclosed around its float value.

The real-valued semantics differs from the engine's floats by rounding; proofs
are about the reals, witnesses are confirmed in floats.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import z3

from baliza.rules.expr import (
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
from baliza.rules.model import Table

#: Relative half-width of the enclosure of a transcendental value at a constant argument.
ENCLOSURE_REL = 1e-9

#: Rational enclosure of pi (strings: z3 values are made in the current context).
PI_LO = "3.14159265358979323"
PI_HI = "3.14159265358979324"


@contextmanager
def fresh_context() -> Iterator[z3.Context]:
    """Make a new z3 context the default one (``ctx=None``) inside the block.

    z3 numbers the terms of a context in creation order and its heuristics break
    ties by those numbers, so in the shared global context the model found (and
    whether a query fits its ``rlimit``) would depend on which tables were analysed
    before in the same process. A fresh context per run makes every verdict a
    function of the table and the options only. Terms made inside must not be
    mixed with terms made outside (module-level z3 values of other modules).
    """
    core: Any = sys.modules["z3.z3"]
    saved = core._main_ctx
    ctx = z3.Context()
    core._main_ctx = ctx
    try:
        yield ctx
    finally:
        core._main_ctx = saved


def rational(value: float) -> z3.ArithRef:
    """The exact rational value of a float as a z3 real."""
    fr = Fraction(value)
    return z3.RealVal(f"{fr.numerator}/{fr.denominator}") if fr.denominator != 1 else \
        z3.RealVal(fr.numerator)


def to_float(val: Any) -> float:
    """A float for a z3 numeral (rational or algebraic) from a model."""
    if z3.is_true(val):
        return 1.0
    if z3.is_false(val):
        return 0.0
    if z3.is_int_value(val):
        return float(val.as_long())
    if z3.is_rational_value(val):
        return float(Fraction(val.numerator_as_long(), val.denominator_as_long()))
    if z3.is_algebraic_value(val):
        approx = val.approx(24)
        return float(Fraction(approx.numerator_as_long(), approx.denominator_as_long()))
    # an uninterpreted or unevaluated term: no value constrained
    try:
        return float(str(val))
    except ValueError:
        return 0.0


@dataclass(frozen=True)
class Obligation:
    """A partial operation: where ``when`` holds the engine evaluates it, and it
    is defined iff ``ok`` holds."""

    op: str
    when: z3.BoolRef
    ok: z3.BoolRef
    expr: Expr


@dataclass
class _App:
    func: str
    args: tuple[z3.ArithRef, ...]
    var: z3.ArithRef


@dataclass
class Ctx:
    """Compilation context for one family of z3 queries (see the module docstring).

    Parameters
    ----------
    table : Table
        The table whose constants (vehicle, params, derived) are compiled.
    prefix : str
        Prefix of the fresh variable names (so that several contexts may share a solver).
    """

    table: Table
    prefix: str = ""
    side: list[z3.BoolRef] = field(default_factory=list)
    obligations: list[Obligation] = field(default_factory=list)
    abstractions: set[str] = field(default_factory=set)
    _apps: list[_App] = field(default_factory=list)
    _consts: dict[str, z3.ArithRef] = field(default_factory=dict)
    _fresh: int = 0
    _record: bool = True
    _pi: z3.ArithRef | None = None

    # -- names -------------------------------------------------------------------

    def fresh(self, base: str) -> z3.ArithRef:
        self._fresh += 1
        return z3.Real(f"{self.prefix}{base}!{self._fresh}")

    @property
    def pi(self) -> z3.ArithRef:
        if self._pi is None:
            self._pi = z3.Real(f"{self.prefix}pi")
            self.side.append(z3.And(z3.RealVal(PI_LO) < self._pi, self._pi < z3.RealVal(PI_HI)))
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
            out = rational(decl.value)
        else:
            out = z3.Real(f"{self.prefix}{name}")
            self.side.append(out == term)
            self.side.extend(_enclose(out, decl.value))
            self.abstractions.add(f"constant {name} enclosed around its float value")
        self._consts[name] = out
        return out

    # -- obligations ---------------------------------------------------------------

    def _oblige(self, op: str, when: z3.BoolRef, ok: z3.BoolRef, e: Expr) -> None:
        if self._record:
            self.obligations.append(Obligation(op, when, ok, e))

    # -- compilation ---------------------------------------------------------------

    def num(self, e: Expr, env: Mapping[str, z3.ArithRef],
            when: z3.BoolRef | None = None) -> z3.ArithRef:
        """Compile a numeric expression; ``when`` is the condition under which it is evaluated."""
        w = z3.BoolVal(True) if when is None else when
        return self._num(e, env, w)

    def bool(self, e: Expr, env: Mapping[str, z3.ArithRef],
             when: z3.BoolRef | None = None) -> z3.BoolRef:
        """Compile a condition; ``when`` is the condition under which it is evaluated."""
        w = z3.BoolVal(True) if when is None else when
        return self._bool(e, env, w)

    def _name(self, e: Name, env: Mapping[str, z3.ArithRef]) -> z3.ArithRef:
        if e.kind == "const" or (e.kind == "param" and e.id not in env):
            return self.const(e.id)
        return env[e.id]

    def _num(self, e: Expr, env: Mapping[str, z3.ArithRef], w: z3.BoolRef) -> z3.ArithRef:
        if isinstance(e, Num):
            return rational(e.value)
        if isinstance(e, Name):
            return self._name(e, env)
        if isinstance(e, Unary):
            return -self._num(e.operand, env, w)
        if isinstance(e, Binary):
            a = self._num(e.left, env, w)
            if e.op == "**":
                assert isinstance(e.right, Num)
                if e.right.value == 0.5:
                    return self._sqrt(a, w, e)
                n = int(e.right.value)
                out: z3.ArithRef = z3.RealVal(1)
                for _ in range(n):
                    out = a if out.eq(z3.RealVal(1)) else out * a
                return out
            b = self._num(e.right, env, w)
            if e.op == "+":
                return a + b
            if e.op == "-":
                return a - b
            if e.op == "*":
                return a * b
            self._oblige("division", w, b != 0, e)
            return a / b
        if isinstance(e, Cond):
            t = self._bool(e.test, env, w)
            return z3.If(t, self._num(e.body, env, z3.And(w, t)),
                         self._num(e.orelse, env, z3.And(w, z3.Not(t))))
        if isinstance(e, Call):
            args = [self._num(a, env, w) for a in e.args]
            return self._call(e, args, w)
        raise TypeError(f"not a number: {type(e).__name__}")

    def _bool(self, e: Expr, env: Mapping[str, z3.ArithRef], w: z3.BoolRef) -> z3.BoolRef:
        if isinstance(e, BoolLit):
            return z3.BoolVal(e.value)
        if isinstance(e, Unary):
            return z3.Not(self._bool(e.operand, env, w))
        if isinstance(e, Compare):
            a, b = self._num(e.left, env, w), self._num(e.right, env, w)
            ops: dict[str, Callable[[Any, Any], z3.BoolRef]] = {
                "<": lambda x, y: x < y, "<=": lambda x, y: x <= y,
                ">": lambda x, y: x > y, ">=": lambda x, y: x >= y,
                "==": lambda x, y: x == y, "!=": lambda x, y: x != y,
            }
            return ops[e.op](a, b)
        if isinstance(e, BoolOp):
            parts: list[z3.BoolRef] = []
            for v in e.values:
                # short-circuit: the i-th operand is evaluated only if the ones before
                # it did not decide the result
                if e.op == "and":
                    cond = z3.And(w, *parts) if parts else w
                else:
                    cond = z3.And(w, *[z3.Not(p) for p in parts]) if parts else w
                parts.append(self._bool(v, env, cond))
            return z3.And(*parts) if e.op == "and" else z3.Or(*parts)
        if isinstance(e, Cond):
            t = self._bool(e.test, env, w)
            return z3.If(t, self._bool(e.body, env, z3.And(w, t)),
                         self._bool(e.orelse, env, z3.And(w, z3.Not(t))))
        raise TypeError(f"not a condition: {type(e).__name__}")

    def _sqrt(self, x: z3.ArithRef, w: z3.BoolRef, e: Expr) -> z3.ArithRef:
        self._oblige("sqrt", w, x >= 0, e)
        if z3.is_rational_value(z3.simplify(x)):
            v = float(Fraction(str(z3.simplify(x))))
            if v >= 0 and math.isqrt(int(v)) ** 2 == v and v == int(v):
                return z3.RealVal(math.isqrt(int(v)))
        q = self.fresh("sqrt")
        self.side.append(z3.Implies(x >= 0, z3.And(q >= 0, q * q == x)))
        return q

    def _call(self, e: Call, args: list[z3.ArithRef], w: z3.BoolRef) -> z3.ArithRef:
        f = e.func
        if f == "abs":
            return z3.If(args[0] >= 0, args[0], -args[0])
        if f in ("min", "max"):
            acc = args[0]
            for a in args[1:]:
                acc = z3.If(a < acc, a, acc) if f == "min" else z3.If(a > acc, a, acc)
            return acc
        if f == "sqrt":
            return self._sqrt(args[0], w, e)
        if f in ("asin", "acos"):
            x = args[0]
            self._oblige(f, w, z3.And(x >= -1, x <= 1), e)
        return self._transcendental(e, args)

    def _transcendental(self, e: Call, args: list[z3.ArithRef]) -> z3.ArithRef:
        f = e.func
        for app in self._apps:  # the same application twice: one variable
            if app.func == f and all(a.eq(b) for a, b in zip(app.args, args, strict=True)):
                return app.var
        y = self.fresh(f)
        x = args[0]
        pi = self.pi
        half = pi / 2
        lem: list[z3.BoolRef] = []
        if f == "atan":
            lem += [y > -half, y < half, (x > 0) == (y > 0), (x < 0) == (y < 0),
                    z3.If(x >= 0, y <= x, y >= x),
                    # concavity on [0, 1]: atan lies above its chord pi/4 * x there
                    z3.Implies(z3.And(x >= 0, x <= 1), y >= pi / 4 * x),
                    z3.Implies(z3.And(x <= 0, x >= -1), y <= pi / 4 * x)]
        elif f == "asin":
            dom = z3.And(x >= -1, x <= 1)
            lem += [z3.Implies(dom, z3.And(y >= -half, y <= half, (x > 0) == (y > 0),
                                           (x < 0) == (y < 0), z3.If(x >= 0, y >= x, y <= x),
                                           # convexity on [0, 1]: the chord bounds asin
                                           z3.If(x >= 0, y <= half * x, y >= half * x)))]
        elif f == "acos":
            dom = z3.And(x >= -1, x <= 1)
            lem += [z3.Implies(dom, z3.And(y >= 0, y <= pi, (x == 1) == (y == 0),
                                           (x > 0) == (y < half), (x < 0) == (y > half)))]
        elif f == "sin":
            lem += [y >= -1, y <= 1, z3.If(x >= 0, y <= x, y >= x),
                    z3.Implies(z3.And(x >= 0, x <= pi), y >= 0),
                    z3.Implies(z3.And(x <= 0, x >= -pi), y <= 0)]
        elif f == "cos":
            lem += [y >= -1, y <= 1, z3.Implies(z3.And(x >= -half, x <= half), y >= 0),
                    y >= 1 - x * x / 2]
        elif f == "tan":
            inside = z3.And(x > -half, x < half)
            lem += [z3.Implies(inside, z3.And((x > 0) == (y > 0), (x < 0) == (y < 0),
                                              z3.If(x >= 0, y >= x, y <= x)))]
        elif f == "atan2":
            a, b = args
            lem += [y >= -pi, y <= pi, z3.Implies(a > 0, y > 0), z3.Implies(a < 0, y < 0),
                    z3.Implies(z3.And(a == 0, b > 0), y == 0)]
        value = _constant_value(e, self.table)
        if value is not None:
            lem += _enclose(y, value)
            self.abstractions.add(f"{f}({', '.join(str(a) for a in e.args)}) enclosed "
                                  "around its float value")
        else:
            self.abstractions.add(f"{f} abstracted by range/monotonicity lemmas")
        # consistency / monotonicity with earlier applications of the same function
        for app in self._apps:
            if app.func == f:
                same = z3.And(*[a == b for a, b in zip(app.args, args, strict=True)])
                lem.append(z3.Implies(same, app.var == y))
                if f in ("atan", "asin", "tan", "acos"):
                    xo = app.args[0]
                    ok = _mono_domain(f, x, xo, half)
                    if f == "acos":
                        lem.append(z3.Implies(z3.And(ok, x < xo), y > app.var))
                    else:
                        lem.append(z3.Implies(z3.And(ok, x < xo), y < app.var))
                        lem.append(z3.Implies(z3.And(ok, x > xo), y > app.var))
                    if f == "acos":
                        lem.append(z3.Implies(z3.And(ok, x > xo), y < app.var))
            lem.extend(_inverse_lemmas(f, args, y, app, half, pi))
        self._apps.append(_App(f, tuple(args), y))
        self.side.extend(lem)
        return y


def _mono_domain(f: str, x: z3.ArithRef, xo: z3.ArithRef, half: z3.ArithRef) -> z3.BoolRef:
    if f in ("asin", "acos"):
        return z3.And(x >= -1, x <= 1, xo >= -1, xo <= 1)
    if f == "tan":
        return z3.And(x > -half, x < half, xo > -half, xo < half)
    return z3.BoolVal(True)


_INVERSE = {"atan": "tan", "asin": "sin", "acos": "cos"}


def _inverse_lemmas(f: str, args: list[z3.ArithRef], y: z3.ArithRef, app: _App,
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


def _enclose(v: z3.ArithRef, value: float) -> list[z3.BoolRef]:
    delta = ENCLOSURE_REL * max(1.0, abs(value))
    return [v >= rational(value - delta), v <= rational(value + delta)]


def _constant_value(e: Expr, table: Table) -> float | None:
    """The float value of ``e`` if it reads only constants, else ``None``."""
    from baliza.rules.evaluate import EvalError, compile_scalar

    if any(n.kind not in ("const", "param") for n in e.walk() if isinstance(n, Name)):
        return None
    try:
        v = float(compile_scalar(e)(dict(table.constants)))
    except (EvalError, KeyError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


# ----------------------------------------------------------------------------- budgets

def budget_solver(rlimit: int, timeout: float) -> z3.Solver:
    """A solver whose every ``check`` gets ``rlimit`` resource units (deterministic)
    and at most ``timeout`` seconds (backstop)."""
    s = z3.Solver()
    if rlimit > 0:
        s.set("rlimit", int(rlimit))
    s.set("timeout", max(1, int(timeout * 1000)))
    return s


def unknown_reason(raw: str, rlimit: int, timeout: float, seconds: float) -> str:
    """A readable reason for an ``unknown`` answer of a :func:`budget_solver`.

    ``raw`` is ``solver.reason_unknown()``, ``seconds`` the wall time of the query:
    an answer cut near the wall-clock backstop is flagged as machine-dependent; any
    other cancellation is the deterministic resource limit."""
    if seconds >= 0.9 * timeout:
        return (f"wall-clock backstop of {timeout:g} s reached (machine-dependent; raise "
                f"--timeout or lower --rlimit): z3: {raw}")
    if raw in ("canceled", "timeout", "max. resource limit exceeded", "resource limits reached") \
            or "resource limit" in raw:
        return f"resource limit of {rlimit:,} z3 units exhausted (deterministic; see --rlimit)"
    return f"z3: {raw}"


def check(solver: z3.Solver, *assumptions: z3.BoolRef) -> tuple[z3.CheckSatResult, str]:
    """``solver.check(*assumptions)`` and z3's reason when the answer is ``unknown``."""
    res = solver.check(*assumptions)
    reason = solver.reason_unknown() if res == z3.unknown else ""
    return res, reason


def model_value(model: z3.ModelRef, term: z3.ExprRef) -> float:
    """The float value of ``term`` in ``model`` (completing unconstrained variables)."""
    return to_float(model.eval(term, model_completion=True))
