"""The geometry in z3: the table's latch, start guard and arcs translated exactly
(:class:`verify.solver.encode.Ctx` with ``exact_trig``) over the domain (:class:`Sym`,
:func:`make_sym`), and one budgeted query (:class:`Budget`, :func:`check`,
:func:`validity`). Every term and solver of one geometry run is made in the run's z3
context, passed explicitly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import z3

from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_GEOMETRY_RLIMIT
from baliza.verify.geometry.spec import Spec, odometer_on_path
from baliza.verify.results import Verdict
from baliza.verify.solver.angles import Ang, Unsupported, reciprocal_times
from baliza.verify.solver.encode import Ctx
from baliza.verify.solver.numerals import rational, to_float
from baliza.verify.solver.options import budget_solver, unknown_reason


@dataclass
class Sym:
    """One translation: the domain, the latch, the start guard, the arcs' tangents."""

    sp: Spec
    tr: Ctx
    d: z3.ArithRef
    p: z3.ArithRef
    env: dict[str, Any]
    admitted: z3.BoolRef
    t1: z3.ArithRef
    t2: z3.ArithRef
    r1: z3.ArithRef
    r2: z3.ArithRef
    q: z3.ArithRef  # planned length of the S: F = (-q, -(W + d))
    odo_I: z3.ArithRef  # noqa: N815 - ideal odometer at I
    domain: list[z3.BoolRef] = field(default_factory=list)

    @property
    def z3ctx(self) -> z3.Context:
        """The z3 context of every term of the translation."""
        return self.tr.z3ctx

    @property
    def h(self) -> z3.ArithRef:
        return rational(self.sp.W, self.z3ctx) + self.d


def make_sym(sp: Spec, prefix: str, z3ctx: z3.Context) -> Sym:
    """The z3 terms of the maneuver in ``z3ctx``, their variables named ``prefix.*``."""
    t = sp.table
    tr = Ctx(t, f"{prefix}.", z3ctx, exact_trig=True)
    zc = z3ctx
    d, p = z3.Real(f"{prefix}.d", zc), z3.Real(f"{prefix}.p", zc)
    domain = [d >= rational(sp.d_lo, zc), d <= rational(sp.d_hi, zc),
              p >= rational(sp.p_lo, zc), p <= rational(sp.p_hi, zc)]
    # One variable per register within its declared range. They occur in no other
    # constraint (the registers at I are computed below), so they change no verdict; they
    # are kept because nlsat's variable order, and with it the time a certificate takes
    # (0.01 s vs 14 s for the paper's rear car on arc 1), depends on them.
    for r in t.registers:
        v = tr.fresh(f"reg.{r.name}")
        if r.lo is not None:
            tr.add(v >= rational(r.lo, zc))
        if r.hi is not None:
            tr.add(v <= rational(r.hi, zc))
    env: dict[str, Any] = {r.name: rational(r.init, zc) for r in t.registers}
    env[sp.gap] = p
    w = rational(sp.W / 2, zc)
    ideal = {"SR1": w + d, "SF1": w + d, "heading": Ang(z3.RealVal(0, zc), z3.RealVal(1, zc))}
    for i in t.inputs:
        if i.name in ideal:
            env[i.name] = ideal[i.name]
    for k, tn in enumerate(sp.path):
        env["odometer"] = z3.simplify(odometer_on_path(sp, k, p))
        last = k == len(sp.path) - 1
        for a in tn.assignments:
            if a.register == sp.gap:
                env[sp.gap] = p  # the measured gap is the true gap (set right after)
                continue
            val = tr.num(a.expr, env)
            if not isinstance(val, Ang):
                if not z3.is_rational_value(z3.simplify(val)):
                    val = tr.define(f"latch.{a.register}" if last else f"{tn.id}.{a.register}",
                                    val)
            env[a.register] = val
    odo_I = z3.simplify(odometer_on_path(sp, len(sp.path), p))  # noqa: N806
    # inputs are not readable after the latch unless the caller binds them again
    after = {k: v for k, v in env.items() if k not in {i.name for i in t.inputs}}
    admitted = z3.And(tr.bool(sp.start.guard, after),
                      *[z3.Not(tr.bool(x.guard, after)) for x in sp.earlier])
    t1 = tr.tan_of(sp.arc1.outputs["steer"], after)
    t2 = tr.tan_of(sp.arc2.outputs["steer"], after)
    l_ = rational(sp.l, zc)
    r1 = z3.simplify(reciprocal_times(l_, -t1))
    r2 = z3.simplify(reciprocal_times(l_, t2))
    q = after[sp.planned]
    if isinstance(q, Ang):
        raise Unsupported(f"the planned length '{sp.planned}' is an angle")
    return Sym(sp, tr, d, p, after, admitted, t1, t2, r1, r2, q, odo_I, domain)


@dataclass(frozen=True)
class Outcome:
    """The answer of one query: proved (unsat), violated (with a model) or unknown."""

    verdict: Verdict
    model: dict[str, float] | None
    reason: str
    seconds: float


@dataclass(frozen=True)
class Budget:
    """Budget of one geometry query: ``rlimit`` z3 resource units (deterministic),
    ``timeout`` seconds of wall clock (backstop only; see :mod:`verify.solver.encode`)."""

    rlimit: int = DEFAULT_GEOMETRY_RLIMIT
    timeout: float = DEFAULT_BACKSTOP

    def share(self, fraction: float) -> Budget:
        """A smaller budget for a cheap first attempt (e.g. a certificate before the
        direct query); still deterministic."""
        return Budget(max(1, int(self.rlimit * fraction)) if self.rlimit > 0 else 0,
                      self.timeout)


def check(z3ctx: z3.Context, constraints: Sequence[z3.BoolRef], budget: Budget,
          watch: Mapping[str, z3.ArithRef]) -> Outcome:
    """Satisfiability of ``constraints`` (terms of ``z3ctx``) within ``budget``; a model
    gives the ``watch`` terms' values."""
    t0 = time.perf_counter()
    s = budget_solver(budget.rlimit, budget.timeout, z3ctx)
    s.add(*constraints)
    r = s.check()
    dt = time.perf_counter() - t0
    if r == z3.unsat:
        return Outcome(Verdict.PROVED, None, "z3: the negation is unsatisfiable", dt)
    if r == z3.sat:
        m = s.model()
        vals: dict[str, float] = {}
        for k, term in watch.items():
            try:
                vals[k] = to_float(m.eval(term, model_completion=True), digits=30)
            except ValueError:
                continue
        return Outcome(Verdict.VIOLATED, vals, "z3 found values", dt)
    return Outcome(Verdict.UNKNOWN, None,
                   unknown_reason(s.reason_unknown(), budget.rlimit, budget.timeout, dt), dt)


def validity(sym: Sym, extra: Sequence[z3.BoolRef], budget: Budget) -> str | None:
    """None if every translated operation is defined (and exact) on the domain, else why not."""
    base = [*sym.domain, *sym.tr.side, *extra]
    for what, cond in sym.tr.valid:
        out = check(sym.z3ctx, [*base, z3.Not(cond)], budget, {"d": sym.d, "p": sym.p})
        if out.verdict is Verdict.VIOLATED:
            m = out.model or {}
            return f"{what} (e.g. at d={m.get('d', math.nan):.6g}, p={m.get('p', math.nan):.6g})"
        if out.verdict is Verdict.UNKNOWN:
            return f"could not show that the translation is exact: {what} ({out.reason})"
    return None
