"""Rule expressions as z3 terms: the one translator, exact where possible, soundly
abstracted otherwise.

A :class:`Ctx` compiles :class:`rules.expr.Expr` trees into z3 ``Real``/``Bool``
terms for one family of queries, every term in its z3 context
(:attr:`Ctx.z3ctx`). Besides the term it records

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
    a fresh variable with sound lemmas (:mod:`verify.solver.lemmas`): ranges
    (``atan`` in (-pi/2, pi/2), ``asin`` in [-pi/2, pi/2] ...), sign (``sign atan
    x = sign x``), magnitude (``|atan x| <= |x|``, ``|asin x| >= |x|``, ``|sin x|
    <= |x|``), functional consistency and monotonicity between every two
    applications of the same function, and inverse lemmas between
    ``atan``/``tan``, ``asin``/``sin`` and ``acos``/``cos`` applications (``x <=
    tan t -> atan x <= t`` for ``t`` in (-pi/2, pi/2)). When the argument is a
    constant, the value is also enclosed in ``[v - delta, v + delta]`` around the
    float value ``v`` with a relative ``delta`` of :data:`lemmas.ENCLOSURE_REL` --
    this assumes the C library's result and the float rounding of the argument
    are within that bound (an approximation, recorded in :attr:`Ctx.abstractions`).
``pi``
    a variable enclosed between two 18-digit rationals around pi (sound).
constants (vehicle, params, derived)
    a rational equal to the float value when the defining expression is
    rational arithmetic on literals; otherwise a variable equal to its
    (compiled) definition and enclosed around its float value.

Exact trigonometry (``exact_trig=True``)
----------------------------------------
For the geometry of the maneuver the same translator keeps angles as (sin, cos)
pairs and eliminates the trigonometric functions exactly instead; what is
recorded then is :attr:`Ctx.valid` (where the translation is defined and exact)
and :attr:`Ctx.side_defined` -- see :mod:`verify.solver.angles`.

The real-valued semantics differs from the engine's floats by rounding; proofs
are about the reals, witnesses are confirmed in floats.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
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
from baliza.verify.solver import lemmas
from baliza.verify.solver.angles import Ang, ExactTrig, Unsupported
from baliza.verify.solver.lemmas import LemmaTrig
from baliza.verify.solver.numerals import rational

#: A compiled value: a z3 real, a z3 Boolean, or (exact trigonometry) an :class:`Ang`.
Value = Any


def _is_number(v: object) -> bool:
    """A z3 numeral (a rational or algebraic value), not a term with variables."""
    return isinstance(v, z3.ArithRef) and (z3.is_rational_value(v) or z3.is_algebraic_value(v))


@dataclass(frozen=True)
class Obligation:
    """A partial operation: where ``when`` holds the engine evaluates it, and it
    is defined iff ``ok`` holds."""

    op: str
    when: z3.BoolRef
    ok: z3.BoolRef
    expr: Expr


_COMPARE: dict[str, Callable[[Any, Any], z3.BoolRef]] = {
    "<": lambda x, y: x < y, "<=": lambda x, y: x <= y,
    ">": lambda x, y: x > y, ">=": lambda x, y: x >= y,
    "==": lambda x, y: x == y, "!=": lambda x, y: x != y,
}


@dataclass
class Ctx(LemmaTrig, ExactTrig):
    """Compilation context for one family of z3 queries (see the module docstring).

    Parameters
    ----------
    table : Table
        The table whose constants (vehicle, params, derived) are compiled.
    prefix : str
        Prefix of the fresh variable names (so that several contexts may share a solver).
    z3ctx : z3.Context
        The z3 context every term is made in (a new one by default). All the
        translators and solvers of one run share one context, made for that run:
        z3 numbers terms in creation order and breaks ties by those numbers, so a
        context of its own makes every verdict a function of the table and the
        options only, never of what ran before in the process.
    exact_trig : bool
        Angles as (sin, cos) pairs instead of abstracted trigonometric functions
        (the geometry; see the module docstring).

    Attributes (``exact_trig``)
    ---------------------------
    side_defined : list of z3.BoolRef
        The defining constraints of :attr:`side` in the form that holds where the
        operation is defined (assert them in queries restricted to points where
        :attr:`valid` has been shown).
    valid : list of (str, z3.BoolRef)
        Conditions under which the translated expressions are defined and the
        angle comparisons exact; the caller must show they hold.
    approximations : set of str
        Float evaluations used (trig of constants).
    """

    table: Table
    prefix: str = ""
    z3ctx: z3.Context = field(default_factory=z3.Context)
    exact_trig: bool = False
    side: list[z3.BoolRef] = field(default_factory=list)
    obligations: list[Obligation] = field(default_factory=list)
    abstractions: set[str] = field(default_factory=set)
    side_defined: list[z3.BoolRef] = field(default_factory=list)
    valid: list[tuple[str, z3.BoolRef]] = field(default_factory=list)
    approximations: set[str] = field(default_factory=set)
    atoms: list[Ang] = field(default_factory=list)
    _apps: list[lemmas.App] = field(default_factory=list)
    _consts: dict[str, z3.ArithRef] = field(default_factory=dict)
    _fresh: int = 0
    _record: bool = True
    _pi: z3.ArithRef | None = None
    _rad: dict[int, Ang] = field(default_factory=dict)
    _keep: list[Ang] = field(default_factory=list)

    def __post_init__(self) -> None:
        #: the float constants of the table (the exact mode's values of names)
        self.constants: Mapping[str, float] = self.table.constants

    def share(self, other: Ctx, constants: Iterable[str] = ()) -> None:
        """Translate in one query with ``other`` (another table's translator in the
        same z3 context): reuse its ``pi``, its transcendental applications (one
        variable for the same application, and the consistency and monotonicity
        lemmas between the applications of both) and its terms of the named
        ``constants``, which the caller has found defined alike in both tables.

        Every lemma is a fact about the real functions, so sharing never excludes
        a behaviour of either table; it only lets z3 see that ``atan(l / R)`` of
        one table is ``atan(l / R)`` of the other.
        """
        if other.z3ctx is not self.z3ctx:
            raise ValueError("shared translators must use the same z3 context")
        self._pi = other.pi
        self._apps = other._apps
        for name in constants:
            self._consts[name] = other.const(name)

    # -- names -------------------------------------------------------------------

    def fresh(self, base: str) -> z3.ArithRef:
        """A fresh real named ``<prefix><base>!<n>`` (``.<n>`` with exact trigonometry)."""
        self._fresh += 1
        sep = "." if self.exact_trig else "!"
        return z3.Real(f"{self.prefix}{base}{sep}{self._fresh}", self.z3ctx)

    def add(self, fact: z3.BoolRef, when: z3.BoolRef | None = None) -> None:
        """Record a defining constraint ``fact`` that holds wherever ``when`` does."""
        self.side_defined.append(fact)
        self.side.append(fact if when is None else z3.Implies(when, fact))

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

    def _name(self, e: Name, env: Mapping[str, Value]) -> Value:
        if self.exact_trig:
            return self._exact_name(e, env)
        if e.kind == "const" or (e.kind == "param" and e.id not in env):
            return self.const(e.id)
        return env[e.id]

    # -- definedness ---------------------------------------------------------------

    def _oblige(self, op: str, when: z3.BoolRef, ok: z3.BoolRef, e: Expr) -> None:
        if self._record:
            self.obligations.append(Obligation(op, when, ok, e))

    # -- compilation ---------------------------------------------------------------

    def num(self, e: Expr, env: Mapping[str, Value], when: z3.BoolRef | None = None) -> Value:
        """Compile a numeric expression (a z3 real, or an :class:`Ang` with exact
        trigonometry); ``when`` is the condition under which it is evaluated."""
        out = self._val(e, env, self._when(when))
        if isinstance(out, z3.BoolRef):
            self._mismatch(f"expected a number in '{e}'")
        return out

    def real(self, e: Expr, env: Mapping[str, Value]) -> z3.ArithRef:
        """Compile a numeric expression that must not be an angle."""
        out = self.num(e, env)
        if isinstance(out, Ang):
            raise Unsupported(f"'{e}' is an angle; the geometry needs its sine or tangent")
        return out

    def bool(self, e: Expr, env: Mapping[str, Value],
             when: z3.BoolRef | None = None) -> z3.BoolRef:
        """Compile a condition; ``when`` is the condition under which it is evaluated."""
        out = self._val(e, env, self._when(when))
        if not isinstance(out, z3.BoolRef):
            self._mismatch(f"expected a condition in '{e}'")
        return out

    def _when(self, when: z3.BoolRef | None) -> z3.BoolRef | None:
        # the condition threaded through the compilation (``w``): None exactly with
        # exact trigonometry, which records validity conditions, not where they are
        # evaluated
        if self.exact_trig:
            return None
        return z3.BoolVal(True, self.z3ctx) if when is None else when

    def _mismatch(self, what: str) -> None:
        raise Unsupported(what) if self.exact_trig else TypeError(what)

    def _val(self, e: Expr, env: Mapping[str, Value], w: z3.BoolRef | None) -> Value:
        if isinstance(e, Num):
            return rational(e.value, self.z3ctx)
        if isinstance(e, BoolLit):
            return z3.BoolVal(e.value, self.z3ctx)
        if isinstance(e, Name):
            return self._name(e, env)
        if isinstance(e, Unary):
            a = self._val(e.operand, env, w)
            return z3.Not(a) if e.op == "not" else -a
        if isinstance(e, Binary):
            return self._binary(e, env, w)
        if isinstance(e, Compare):
            return self._compare(e, env, w)
        if isinstance(e, BoolOp):
            return self._boolop(e, env, w)
        if isinstance(e, Cond):
            return self._cond(e, env, w)
        if isinstance(e, Call):
            return self._call(e, env, w)
        raise Unsupported(f"unknown expression node {type(e).__name__}")

    def _binary(self, e: Binary, env: Mapping[str, Value], w: z3.BoolRef | None) -> Value:
        a = self._val(e.left, env, w)
        if e.op == "**" and not self.exact_trig:
            return self._power(e, a, w)
        b = self._val(e.right, env, w)
        if isinstance(a, Ang) or isinstance(b, Ang):
            return self._angle_binary(e, a, b, w)
        return self._arith(e, a, b, w)

    def _arith(self, e: Binary, a: Any, b: Any, w: z3.BoolRef | None) -> Value:
        if e.op == "+":
            return a + b
        if e.op == "-":
            return a - b
        if e.op == "*":
            return a * b
        if e.op == "/":
            if w is None:  # exact trigonometry: a validity condition
                self.valid.append((f"division by zero in '{e}'", b != 0))
            else:
                self._oblige("division", w, b != 0, e)
            return a / b
        return self._power(e, a, w)

    def _power(self, e: Binary, a: z3.ArithRef, w: z3.BoolRef | None) -> z3.ArithRef:
        assert isinstance(e.right, Num)
        if e.right.value == 0.5:
            return self._sqrt(a, w, e)
        n = int(e.right.value)
        one = z3.RealVal(1, self.z3ctx)
        out: z3.ArithRef = one
        if self.exact_trig:
            for _ in range(n):
                out = out * a
            return z3.simplify(out) if n == 0 else out
        for _ in range(n):
            out = a if out.eq(one) else out * a
        return out

    def _compare(self, e: Compare, env: Mapping[str, Value], w: z3.BoolRef | None) -> z3.BoolRef:
        a, b = self._val(e.left, env, w), self._val(e.right, env, w)
        if isinstance(a, Ang) or isinstance(b, Ang):
            a, b = self._angle_compare(e, a, b)
        out = _COMPARE[e.op](a, b)
        if _is_number(a) and _is_number(b):
            # constants on both sides (e.g. 'W > 0'): fold, exactly, so that an
            # equivalent guard gets the same term
            return z3.BoolVal(z3.is_true(z3.simplify(out)), self.z3ctx)
        return out

    def _boolop(self, e: BoolOp, env: Mapping[str, Value], w: z3.BoolRef | None) -> z3.BoolRef:
        parts: list[z3.BoolRef] = []
        for v in e.values:
            if w is None:
                parts.append(self.bool(v, env))
                continue
            # short-circuit: the i-th operand is evaluated only if the ones before
            # it did not decide the result
            if e.op == "and":
                cond = z3.And(w, *parts) if parts else w
            else:
                cond = z3.And(w, *[z3.Not(p) for p in parts]) if parts else w
            parts.append(self._val(v, env, cond))
        # literal operands fold away ('X and true' is X, 'true or X' is true), so that
        # an equivalent guard gets the same term
        unit, zero = (z3.is_true, z3.is_false) if e.op == "and" else (z3.is_false, z3.is_true)
        if any(zero(p) for p in parts):
            return z3.BoolVal(e.op == "or", self.z3ctx)
        parts = [p for p in parts if not unit(p)]
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return z3.BoolVal(e.op == "and", self.z3ctx)
        return z3.And(*parts, self.z3ctx) if e.op == "and" else z3.Or(*parts, self.z3ctx)

    def _cond(self, e: Cond, env: Mapping[str, Value], w: z3.BoolRef | None) -> Value:
        if w is None:
            return self._exact_cond(e, env)
        t = self._val(e.test, env, w)
        return z3.If(t, self._val(e.body, env, z3.And(w, t)),
                     self._val(e.orelse, env, z3.And(w, z3.Not(t))))

    def _sqrt(self, x: z3.ArithRef, w: z3.BoolRef | None, e: Expr) -> z3.ArithRef:
        if w is None:
            return self._exact_sqrt(x)
        self._oblige("sqrt", w, x >= 0, e)
        if z3.is_rational_value(z3.simplify(x)):
            v = float(Fraction(str(z3.simplify(x))))
            if v >= 0 and math.isqrt(int(v)) ** 2 == v and v == int(v):
                return z3.RealVal(math.isqrt(int(v)), self.z3ctx)
        q = self.fresh("sqrt")
        self.side.append(z3.Implies(x >= 0, z3.And(q >= 0, q * q == x)))
        return q

    def _call(self, e: Call, env: Mapping[str, Value], w: z3.BoolRef | None) -> Value:
        f = e.func
        args = [self._val(a, env, w) for a in e.args]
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
        if self.exact_trig:
            return self._exact_call(e, args)
        if f == "sqrt":
            return self._sqrt(args[0], w, e)
        if f in ("asin", "acos"):
            assert w is not None
            x = args[0]
            self._oblige(f, w, z3.And(x >= -1, x <= 1), e)
        return self._transcendental(e, args)
