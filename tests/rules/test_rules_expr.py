"""The expression language: parsing, unparsing, types, limits, and the two evaluators."""

from __future__ import annotations

import ast
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baliza.rules import expr as X
from baliza.rules.errors import ExprError, Loc
from baliza.rules.evaluate import EvalError, compile_numpy, compile_scalar, evaluate

LOC = Loc("t.yaml", 3, 7)
SCOPE = {n: X.Symbol(n, k) for n, k in
         (("x", "input"), ("y", "input"), ("z", "register"), ("W", "param"), ("R", "register"))}


def parse(text: str | float, expect: X.Type | None = None) -> X.Expr:
    return X.parse_expr(text, LOC, SCOPE, expect=expect, path="p")


def shape(e: X.Expr) -> Any:
    """The tree without locations (for comparing two parses)."""
    fields = {k: v for k, v in vars(e).items() if k != "loc"}
    out = []
    for k, v in fields.items():
        if isinstance(v, X.Expr):
            out.append((k, shape(v)))
        elif isinstance(v, tuple):
            out.append((k, tuple(shape(a) for a in v)))
        else:
            out.append((k, v))
    return (type(e).__name__, tuple(out))


ROUND_TRIPS = [
    ("2 * W + 30 deg", "2 * W + 30 * deg"),
    ("sqrt(2*R*W + (x - y)**2)", "sqrt(2 * R * W + (x - y) ** 2)"),
    ("x - (y - z)", "x - (y - z)"),
    ("(x - y) - z", "x - y - z"),
    ("x / (y * z)", "x / (y * z)"),
    ("-x ** 2", "-x ** 2"),
    ("(-x) ** 2", "(-x) ** 2"),
    ("(-2) ** 2", "(-2) ** 2"),
    ("x * -2", "x * (-2)"),
    ("not x < 1 or y > 2 and z == 3", "not x < 1 or y > 2 and z == 3"),
    ("not (x < 1 or y > 2)", "not (x < 1 or y > 2)"),
    ("(x < 1 or y > 2) and z != 0", "(x < 1 or y > 2) and z != 0"),
    ("0 < x <= 1", "0 < x and x <= 1"),
    ("x if y > 0 else -x", "x if y > 0 else -x"),
    ("1 + (x if y > 0 else z)", "1 + (x if y > 0 else z)"),
    ("(x if y > 0 else z) * 2", "(x if y > 0 else z) * 2"),
    ("atan2(y, x) - asin(x / 2)", "atan2(y, x) - asin(x / 2)"),
    ("min(x, y, z) + max(x, 0.5)", "min(x, y, z) + max(x, 0.5)"),
    ("x ** 0.5", "x ** 0.5"),
    ("abs(x) <= 30 deg", "abs(x) <= 30 * deg"),
    ("true", "true"),
    ("0.1 + 1e20", "0.1 + 1e+20"),
]


@pytest.mark.parametrize(("text", "shown"), ROUND_TRIPS)
def test_unparse_round_trip(text: str, shown: str) -> None:
    e = parse(text)
    assert X.unparse(e) == shown == str(e)
    again = parse(X.unparse(e))
    assert shape(again) == shape(e)
    env = {"x": 0.7, "y": -0.3, "z": 2.0, "W": 260.0, "R": 580.0}
    assert evaluate(again, env) == evaluate(e, env)


@pytest.mark.parametrize(("text", "typ"), [
    ("x + 1", "num"), ("x > 1", "bool"), ("not x > 1", "bool"), ("abs(x)", "num"),
    ("x if x > 0 else 0", "num"), ("x > 0 if y > 0 else x < 0", "bool"), ("-x", "num"),
    ("true", "bool"), ("1 < x < 2", "bool"), ("x > 1 and y > 1", "bool"), ("pi", "num"),
])
def test_types(text: str, typ: str) -> None:
    assert parse(text).type == typ


@pytest.mark.parametrize(("text", "expect", "message", "col"), [
    ("x > 3", "num", "expected a number here, got a condition", 7),
    ("x + 1", "bool", "expected a condition (true/false) here, got a number", 7),
    ("(x > 1) + 2", "num", "expected a number here, got a condition", 8),
    ("not x", "bool", "expected a condition (true/false) here, got a number", 11),
    ("x > 1 and y", "bool", "expected a condition (true/false) here, got a number", 17),
    ("x if y else 1", "num", "expected a condition", 12),
    ("x if y > 1 else y > 2", "num", "both branches of 'if ... else' must have the same type", 23),
    ("abs(x > 1)", "num", "expected a number here", 11),
])
def test_type_errors(text: str, expect: X.Type, message: str, col: int) -> None:
    with pytest.raises(ExprError) as info:
        parse(text, expect)
    assert message in info.value.message
    assert info.value.loc == Loc("t.yaml", 3, col)
    assert info.value.path == "p"


def test_yaml_numbers_and_booleans() -> None:
    assert shape(parse(12)) == shape(X.Num(LOC, 12.0))
    assert parse(True).type == "bool"
    with pytest.raises(ExprError, match="not finite"):
        parse(float("inf"))


def test_deg() -> None:
    assert evaluate(parse("30 deg"), {}) == pytest.approx(math.pi / 6)
    assert evaluate(parse("sin(30 deg)"), {}) == pytest.approx(0.5)
    assert evaluate(parse("(x + 1)   deg"), {"x": 89.0}) == pytest.approx(math.pi / 2)
    assert evaluate(parse("-180 deg"), {}) == pytest.approx(-math.pi)
    assert evaluate(parse("x*deg"), {"x": 180.0}) == pytest.approx(math.pi)
    with pytest.raises(ExprError, match="write '30 deg' with a space"):
        parse("30deg")


@pytest.mark.parametrize(("x", "expected"), [(0.0, False), (0.5, True), (1.0, True), (2.0, False)])
def test_chained_comparison(x: float, expected: bool) -> None:
    e = parse("0 < x <= 1")
    assert isinstance(e, X.BoolOp) and e.op == "and" and len(e.values) == 2
    assert [v.op for v in e.values if isinstance(v, X.Compare)] == ["<", "<="]
    assert evaluate(e, {"x": x}) is expected
    assert bool(compile_numpy(e)({"x": np.array([x])})[0]) is expected


def test_locations_of_sub_expressions() -> None:
    e = parse("x + sqrt(y)")
    assert isinstance(e, X.Binary) and isinstance(e.right, X.Call)
    assert e.loc == Loc("t.yaml", 3, 7)
    assert e.right.loc == Loc("t.yaml", 3, 11)
    assert e.right.args[0].loc == Loc("t.yaml", 3, 16)
    e = parse("   x")
    assert e.loc == Loc("t.yaml", 3, 10)


def test_custom_locator_and_hints() -> None:
    def at(i: int) -> Loc:
        return Loc("t.yaml", 10 + i // 4, 1 + i % 4)

    with pytest.raises(ExprError) as info:
        X.parse_expr("x + late", LOC, SCOPE, locate=at, hints={"late": "'late' comes later"})
    assert info.value.loc == Loc("t.yaml", 11, 1)
    assert info.value.message == "'late' comes later"


# --------------------------------------------------------------------- refusals


@pytest.mark.parametrize(("text", "message"), [
    ("x.real", "attribute access (a.b) is not allowed"),
    ("x.real()", "attribute access (a.b) is not allowed"),
    ("x[0]", "subscripts (a[i]) are not allowed"),
    ("foo(x)", "unknown function 'foo'"),
    ("sqr(x)", "unknown function 'sqr' (did you mean 'sqrt'?)"),
    ("(lambda: 1)()", "lambdas are not allowed"),
    ("[x for x in y]", "comprehensions are not allowed"),
    ("max(x for x in y)", "comprehensions are not allowed"),
    ("f'{x}'", "f-strings are not allowed"),
    ("__import__('os')", "names with '__' (dunder) are not allowed"),
    ("().__class__", "names with '__' (dunder) are not allowed"),
    ("(y := 1)", "assignment expressions (:=) are not allowed"),
    ("[x, y]", "lists are not allowed"),
    ("'text'", "str literals are not allowed"),
    ("1j", "complex numbers are not allowed"),
    ("x // 2", "operator '//' is not allowed"),
    ("x % 2", "operator '%' is not allowed"),
    ("x & 1", "operator '&' is not allowed"),
    ("~x", "bitwise operators are not allowed"),
    ("x is y", "'is' and 'in' are not allowed"),
    ("sqrt", "'sqrt' is a function; call it as sqrt(...)"),
    ("sqrt(x, y)", "sqrt() takes 1 argument, got 2"),
    ("min(x)", "min() takes 2 to 8 arguments, got 1"),
    ("abs(x=1)", "keyword arguments are not allowed"),
    ("nan", "non-finite numbers are not allowed"),
    ("1e400", "number is not finite"),
    ("10**31 * 10", "'**' needs a literal exponent"),
    ("9**9**9", "'**' needs a literal exponent 0..8 or 0.5"),
    ("10**400", "'**' needs a literal exponent"),
    ("x ** y", "'**' needs a literal exponent"),
    ("x ** -1", "'**' needs a literal exponent"),
    ("x ** 9", "'**' needs a literal exponent"),
    ("True", "write true/false as 'true'/'false'"),
    ("x >", "syntax error: the expression ends too early"),
    ("", "empty expression"),
    ("x + é", "character 'é' is not allowed"),
    ("xx", "unknown name 'xx' (did you mean 'x'?)"),
])
def test_refused(text: str, message: str) -> None:
    with pytest.raises(ExprError) as info:
        parse(text)
    assert message in info.value.message


def test_integer_literal_too_large() -> None:
    with pytest.raises(ExprError, match="number too large"):
        parse("1" + "0" * 31)


def test_exponent_limits_accept_small_literals() -> None:
    assert evaluate(parse("x ** 8"), {"x": 2.0}) == 256.0
    assert evaluate(parse("x ** 0.5"), {"x": 9.0}) == 3.0
    assert evaluate(parse("x ** 0"), {"x": 9.0}) == 1.0


class _NoParse:
    """Stands in for the ``ast`` module inside rules.expr: parsing is an error."""

    def __getattr__(self, name: str) -> Any:
        return getattr(ast, name)

    @staticmethod
    def parse(*args: object, **kwargs: object) -> None:
        raise AssertionError("ast.parse must not be reached")


@pytest.mark.parametrize(("text", "message", "col"), [
    ("x+" * 200 + "x", f"expression too long (401 characters; limit {X.MAX_LENGTH})", 7),
    ("(" * 17 + "x" + ")" * 17, "more than 16 brackets", 7 + 16),
    ("sqrt(" * 17 + "x" + ")" * 17, "more than 16 brackets", 7 + 16 * 5 + 4),
])
def test_limits_are_applied_before_parsing(text: str, message: str, col: int,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(X, "ast", _NoParse())
    with pytest.raises(ExprError) as info:
        parse(text)
    assert message in info.value.message
    assert info.value.loc == Loc("t.yaml", 3, col)
    assert info.value.path == "p"


def test_limits_boundaries() -> None:
    ok = "x+" * 199 + "x1"
    assert len(ok) == X.MAX_LENGTH
    with pytest.raises(ExprError, match="more than 200 nodes|nested too deeply"):
        parse(ok.replace("x1", "x"))  # a flat sum of 200 terms is still too big a tree
    assert parse("(" * 16 + "x" + ")" * 16).type == "num"
    assert parse("-" * (X.MAX_DEPTH - 1) + "x").type == "num"
    with pytest.raises(ExprError, match=f"more than {X.MAX_DEPTH} levels"):
        parse("-" * (X.MAX_DEPTH + 2) + "x")


def test_names_and_kinds() -> None:
    e = parse("x + z * W + pi")
    assert e.names() == {"x", "z", "W", "pi"}
    kinds = {n.id: n.kind for n in e.walk() if isinstance(n, X.Name)}
    assert kinds == {"x": "input", "z": "register", "W": "param", "pi": "const"}


# ------------------------------------------------------------------- evaluators

NUMERIC = [
    "x + y * z", "x - y / (abs(z) + 1)", "sqrt(abs(x)) + y ** 2", "sin(x) * cos(y) - tan(z / 10)",
    "atan(x) + atan2(y, z)", "min(x, y, z) - max(x, -y)", "x if y > z else -z",
    "-x ** 3 + 0.5 * y", "asin(x / (abs(x) + 1)) + acos(y / (abs(y) + 2))", "30 deg * x",
]
BOOLEAN = [
    "x < y", "x <= y and y < z", "not x > y or z == 0", "-1 < x < 1", "x + y >= z * 2",
    "x > 0 if y > 0 else z > 0",
]

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=8))
def test_scalar_and_numpy_agree(lanes: list[tuple[float, float, float]]) -> None:
    xs, ys, zs = (np.array(c, dtype=float) for c in zip(*lanes, strict=True))
    for text in NUMERIC + BOOLEAN:
        e = parse(text)
        vec = compile_numpy(e)({"x": xs, "y": ys, "z": zs})
        f = compile_scalar(e)
        for i, (x, y, z) in enumerate(lanes):
            scalar = f({"x": x, "y": y, "z": z})
            got = np.broadcast_to(vec, xs.shape)[i]
            if e.type == "bool":
                assert bool(got) is bool(scalar), (text, x, y, z)
            else:
                assert float(got) == pytest.approx(scalar, rel=1e-9, abs=1e-9), (text, x, y, z)


@pytest.mark.parametrize(("text", "env", "message"), [
    ("x / y", {"x": 1.0, "y": 0.0}, "divide(1.0, 0.0) is undefined"),
    ("x / y", {"x": 0.0, "y": -0.0}, "divide(0.0, -0.0) is undefined"),
    ("sqrt(x)", {"x": -1.0}, "sqrt(-1.0) is undefined"),
    ("asin(x)", {"x": 1.5}, "asin(1.5) is undefined"),
    ("acos(x)", {"x": -2.0}, "acos(-2.0) is undefined"),
    ("x ** 0.5", {"x": -4.0}, "power(-4.0, 0.5) is undefined"),
    ("1 + sqrt(x - y)", {"x": 1.0, "y": 2.0}, "sqrt(-1.0) is undefined"),
])
def test_partial_ops_raise_in_scalar_and_give_nan_in_numpy(
        text: str, env: dict[str, float], message: str) -> None:
    e = parse(text)
    with pytest.raises(EvalError) as info:
        compile_scalar(e)(env)
    assert message in info.value.message
    assert info.value.loc.line == 3
    vec = compile_numpy(e)({k: np.array([v, 1.0]) for k, v in env.items()})
    assert math.isnan(vec[0])
    assert not np.isnan(vec[1])


def test_numpy_partial_ops_emit_no_warnings() -> None:
    # filterwarnings=error turns any RuntimeWarning into a failure
    e = parse("sqrt(x) + x / y + asin(y)")
    out = compile_numpy(e)({"x": np.array([-1.0, 4.0]), "y": np.array([0.0, 0.5])})
    assert math.isnan(out[0]) and out[1] == pytest.approx(2.0 + 8.0 + math.asin(0.5))


def test_eval_error_text_names_the_sub_expression() -> None:
    e = parse("1 + x / y")
    with pytest.raises(EvalError) as info:
        evaluate(e, {"x": 1.0, "y": 0.0})
    assert str(info.value) == "t.yaml:3:11: divide(1.0, 0.0) is undefined in 'x / y'"


def test_parse_never_calls_eval(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    def boom(*a: object) -> None:
        raise AssertionError("eval/exec called")

    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    assert evaluate(parse("sqrt(x) + 1"), {"x": 4.0}) == 3.0
    assert isinstance(ast.parse("1", mode="eval"), ast.Expression)
