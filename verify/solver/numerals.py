"""Floats and z3 numerals, both ways: the exact rational of a float, the float of a model value."""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import z3


def rational(value: float, z3ctx: z3.Context) -> z3.ArithRef:
    """The exact rational value of a float as a z3 real of ``z3ctx``."""
    fr = Fraction(value)
    return z3.RealVal(f"{fr.numerator}/{fr.denominator}", z3ctx) if fr.denominator != 1 else \
        z3.RealVal(fr.numerator, z3ctx)


def to_float(val: Any, digits: int = 24) -> float:
    """A float for a z3 numeral (rational, algebraic to ``digits`` decimals, integer or
    Boolean) of a model; :class:`ValueError` for any other term."""
    if z3.is_true(val):
        return 1.0
    if z3.is_false(val):
        return 0.0
    if z3.is_int_value(val):
        return float(val.as_long())
    if z3.is_rational_value(val):
        return float(Fraction(val.numerator_as_long(), val.denominator_as_long()))
    if z3.is_algebraic_value(val):
        approx = val.approx(digits)
        return float(Fraction(approx.numerator_as_long(), approx.denominator_as_long()))
    raise ValueError(f"not a numeral: {val}")


def fraction(t: z3.ArithRef) -> Fraction | None:
    """The exact rational of ``t`` if it simplifies to a rational numeral, else ``None``."""
    t = z3.simplify(t)
    if z3.is_int_value(t):
        return Fraction(t.as_long())
    if z3.is_rational_value(t):
        return Fraction(t.numerator_as_long(), t.denominator_as_long())
    return None


def numeral(t: z3.ArithRef) -> float | None:
    """The float of ``t`` if it simplifies to a rational numeral, else ``None``."""
    v = fraction(t)
    return None if v is None else float(v)


def model_value(model: z3.ModelRef, term: z3.ExprRef) -> float:
    """The float value of ``term`` in ``model`` (completing unconstrained variables)."""
    val = model.eval(term, model_completion=True)
    try:
        return to_float(val)
    except ValueError:
        # an uninterpreted or unevaluated term: no value constrained
        try:
            return float(str(val))
        except ValueError:
            return 0.0
