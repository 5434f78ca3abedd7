"""The tight enclosure of a transcendental function at a rational numeral
(``lemmas.numeral_enclosure``), against exact rational series, and the latched
relations proved by the table's structure (``properties.latched_by_structure``)."""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

import z3
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.rules import load, load_text
from baliza.rules.loader import bundled_tables
from baliza.verify.solver.lemmas import numeral_enclosure
from baliza.verify.solver.properties import aux_props, latched_by_structure

CTX = z3.Context()


def _series(f: str, x: Fraction, terms: int = 40) -> tuple[Fraction, Fraction]:
    """An exact rational interval holding ``f(x)`` (Taylor series, |x| <= 1/2 for
    atan/asin, |x| <= 4 for sin/cos), with the truncation error bounded by the
    first omitted term (alternating series) or a geometric tail (asin)."""
    total = Fraction(0)
    if f in ("sin", "cos"):
        k0 = 1 if f == "sin" else 0
        term = x if f == "sin" else Fraction(1)
        for n in range(terms):
            total += term
            k = k0 + 2 * n
            term = -term * x * x / ((k + 1) * (k + 2))
        return total - abs(term), total + abs(term)
    if f == "atan":
        for n in range(terms):
            total += (-1) ** n * x ** (2 * n + 1) / (2 * n + 1)
        err = abs(x) ** (2 * terms + 1)
        return total - err, total + err
    assert f == "asin"
    coef = Fraction(1)
    for n in range(terms):
        total += coef * x ** (2 * n + 1) / (2 * n + 1)
        coef = coef * (2 * n + 1) * (2 * n + 2) / (4 * (n + 1) ** 2)
    # the coefficients are below 1: the tail is at most |x|^(2N+1) / (1 - x^2)
    err = abs(x) ** (2 * terms + 1) / (1 - x * x)
    return total - err, total + err


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(["sin", "cos", "atan", "asin"]),
       st.integers(-1000, 1000), st.integers(1, 2000))
def test_enclosure_holds_the_exact_value(f: str, num: int, den: int) -> None:
    x = Fraction(num, den)
    limit = Fraction(1, 2) if f in ("atan", "asin") else Fraction(4)
    if abs(x) > limit:
        x = x / (abs(x) / limit) if x else x
    got = numeral_enclosure(f, [z3.RealVal(f"{x.numerator}/{x.denominator}", CTX)])
    assert got is not None
    lo, hi = got
    exact_lo, exact_hi = _series(f, x)
    assert Fraction(lo) <= exact_lo and exact_hi <= Fraction(hi)
    assert hi - lo <= 1e-8 * max(1.0, abs(hi))


def test_no_enclosure_where_the_slope_is_unbounded() -> None:
    one = z3.RealVal(1, CTX)
    assert numeral_enclosure("asin", [one]) is None
    assert numeral_enclosure("acos", [-one]) is None
    assert numeral_enclosure("asin", [z3.RealVal("3/2", CTX)]) is None
    assert numeral_enclosure("tan", [z3.RealVal(str(Fraction(math.pi / 2)), CTX)]) is None
    # a term that is not a numeral gets the lemmas only
    assert numeral_enclosure("sin", [z3.Real("x", CTX)]) is None


def test_paper_latched_radius_holds_by_structure() -> None:
    t = load("paper")
    cands = aux_props(t)
    got = {p.id for p in latched_by_structure(t, cands)}
    for state in ("PLAN", "ARC1", "ARC2", "CENTRE", "PARKED"):
        assert f"aux.latched.S2.stop.R.{state}" in got
    # SEARCH is initial and POSITION is entered by S1.gap-found, which sets p
    assert not any(p.endswith(".SEARCH") for p in got)


def test_a_transition_that_reassigns_a_read_register_voids_the_relation() -> None:
    text = Path(bundled_tables()["paper"]).read_text()
    edited = text.replace("    from: PLAN\n    to: ARC1\n    when: R >= R_min\n",
                          "    from: PLAN\n    to: ARC1\n    when: R >= R_min\n"
                          "    set: {d: d + 1}\n")
    assert edited != text
    t = load_text(edited, "edited.yaml")
    got = {p.id for p in latched_by_structure(t, aux_props(t))}
    # R == f(d, p) holds in PLAN still, but not after S3.go changed d
    assert "aux.latched.S2.stop.R.PLAN" in got
    for state in ("ARC1", "ARC2", "CENTRE", "PARKED"):
        assert f"aux.latched.S2.stop.R.{state}" not in got
