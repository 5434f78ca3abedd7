"""The guard and output expression language: one parser, several backends.

Expressions are written in a small, Python-like syntax::

    sqrt(2*R_min*W + (L - b)**2)          # Eq. 1
    SR1 < d_min + W and odometer - x0 > 10
    -atan(l / R)
    30 deg                                # = 30 * pi/180 [rad]

They are parsed **once**, with :func:`ast.parse` restricted by an allow-list
(never ``eval``), into a typed tree of frozen dataclasses that carry their
source position. Backends compile that tree: :mod:`rules.evaluate` (plain
floats and numpy arrays) and ``verify.z3terms`` (z3 terms).

Limits are applied *before* parsing: at most :data:`MAX_LENGTH` characters and
:data:`MAX_PAREN_DEPTH` nested brackets; after parsing at most
:data:`MAX_NODES` nodes and :data:`MAX_DEPTH` levels. ``**`` takes only a small
literal exponent (0..8 or 0.5), so ``9**9**9`` is refused rather than computed.

Every name is resolved at load time against a scope of numeric symbols; the
tree is type-checked (``num`` vs ``bool``).
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Literal

from baliza.rules.errors import ExprError, Loc, did_you_mean

MAX_LENGTH = 400
MAX_PAREN_DEPTH = 16
MAX_DEPTH = 64
MAX_NODES = 200
MAX_EXPONENT = 8

Type = Literal["num", "bool"]
Kind = Literal["const", "param", "input", "register", "output", "metric"]

FUNCTIONS: dict[str, tuple[int, int]] = {
    # name: (min args, max args)
    "abs": (1, 1),
    "min": (2, 8),
    "max": (2, 8),
    "sqrt": (1, 1),
    "sin": (1, 1),
    "cos": (1, 1),
    "tan": (1, 1),
    "asin": (1, 1),
    "acos": (1, 1),
    "atan": (1, 1),
    "atan2": (2, 2),
}

CONSTANTS: dict[str, float] = {"pi": math.pi, "deg": math.pi / 180.0}


@dataclass(frozen=True)
class Expr:
    """Base of all expression nodes; ``loc`` is where the node starts."""

    loc: Loc

    @property
    def type(self) -> Type:
        raise NotImplementedError

    def children(self) -> tuple[Expr, ...]:
        return ()

    def walk(self) -> Iterator[Expr]:
        """This node and all below it, depth first."""
        stack: list[Expr] = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children()))

    def names(self) -> set[str]:
        """Names of all symbols the expression reads."""
        return {n.id for n in self.walk() if isinstance(n, Name)}

    def __str__(self) -> str:
        return unparse(self)


@dataclass(frozen=True)
class Num(Expr):
    value: float

    @property
    def type(self) -> Type:
        return "num"


@dataclass(frozen=True)
class BoolLit(Expr):
    value: bool

    @property
    def type(self) -> Type:
        return "bool"


@dataclass(frozen=True)
class Name(Expr):
    id: str
    kind: Kind

    @property
    def type(self) -> Type:
        return "num"


@dataclass(frozen=True)
class Unary(Expr):
    op: Literal["-", "not"]
    operand: Expr

    @property
    def type(self) -> Type:
        return "bool" if self.op == "not" else "num"

    def children(self) -> tuple[Expr, ...]:
        return (self.operand,)


@dataclass(frozen=True)
class Binary(Expr):
    op: Literal["+", "-", "*", "/", "**"]
    left: Expr
    right: Expr

    @property
    def type(self) -> Type:
        return "num"

    def children(self) -> tuple[Expr, ...]:
        return (self.left, self.right)


@dataclass(frozen=True)
class Compare(Expr):
    op: Literal["<", "<=", ">", ">=", "==", "!="]
    left: Expr
    right: Expr

    @property
    def type(self) -> Type:
        return "bool"

    def children(self) -> tuple[Expr, ...]:
        return (self.left, self.right)


@dataclass(frozen=True)
class BoolOp(Expr):
    op: Literal["and", "or"]
    values: tuple[Expr, ...]

    @property
    def type(self) -> Type:
        return "bool"

    def children(self) -> tuple[Expr, ...]:
        return self.values


@dataclass(frozen=True)
class Call(Expr):
    func: str
    args: tuple[Expr, ...]

    @property
    def type(self) -> Type:
        return "num"

    def children(self) -> tuple[Expr, ...]:
        return self.args


@dataclass(frozen=True)
class Cond(Expr):
    """``body if test else orelse`` (both branches numbers or both booleans)."""

    test: Expr
    body: Expr
    orelse: Expr

    @property
    def type(self) -> Type:
        return self.body.type

    def children(self) -> tuple[Expr, ...]:
        return (self.test, self.body, self.orelse)


_BINOPS: dict[type, str] = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_CMPOPS: dict[type, str] = {
    ast.Lt: "<",
    ast.LtE: "<=",
    ast.Gt: ">",
    ast.GtE: ">=",
    ast.Eq: "==",
    ast.NotEq: "!=",
}
_DEG = re.compile(r"(?<=[0-9.)])(\s+)deg\b")
#: a numeric literal with a digit-group separator (``1_000``), not part of a name
_UNDERSCORE_NUMBER = re.compile(r"(?<![A-Za-z0-9_.])[0-9][0-9]*_[0-9_]*(\.[0-9_]*)?")
_FORBIDDEN_HINTS: dict[type, str] = {
    ast.Attribute: "attribute access (a.b) is not allowed",
    ast.Subscript: "subscripts (a[i]) are not allowed",
    ast.Lambda: "lambdas are not allowed",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
    ast.JoinedStr: "f-strings are not allowed",
    ast.FormattedValue: "f-strings are not allowed",
    ast.NamedExpr: "assignment expressions (:=) are not allowed",
    ast.Starred: "starred arguments are not allowed",
    ast.Await: "await is not allowed",
    ast.Yield: "yield is not allowed",
    ast.YieldFrom: "yield is not allowed",
    ast.List: "lists are not allowed in expressions",
    ast.Tuple: "tuples are not allowed in expressions",
    ast.Dict: "dicts are not allowed in expressions",
    ast.Set: "sets are not allowed in expressions",
}


@dataclass(frozen=True)
class Symbol:
    """A name an expression may read."""

    name: str
    kind: Kind


def _prescan(text: str, locate: Callable[[int], Loc], path: str = "") -> None:
    loc = locate(0)
    if len(text) > MAX_LENGTH:
        raise ExprError(
            f"expression too long ({len(text)} characters; limit {MAX_LENGTH}); "
            "split it with a derived quantity",
            loc,
            path,
        )
    if not text.strip():
        raise ExprError("empty expression", loc, path)
    for i, ch in enumerate(text):
        if ord(ch) > 126 or (ord(ch) < 32 and ch not in "\t\n"):
            raise ExprError(f"character {ch!r} is not allowed in expressions", locate(i), path)
    depth = 0
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
            if depth > MAX_PAREN_DEPTH:
                raise ExprError(
                    f"expression nested too deeply (more than {MAX_PAREN_DEPTH} brackets)",
                    locate(i),
                    path,
                )
        elif ch in ")]}":
            depth -= 1
    m = _UNDERSCORE_NUMBER.search(text)
    if m:
        raise ExprError(f"'{m.group(0)}': write numbers without '_' separators (YAML 1.1 and "
                        "YAML 1.2 read them differently)", locate(m.start()), path)
    if "#" in text:
        # A YAML comment ends a plain scalar, but inside a block (| >) or quoted
        # scalar a '#' is text; Python's tokenizer would then silently drop the
        # rest of its line, so the guard would mean less than it says.
        raise ExprError("'#' inside an expression: in a block (| or >) or quoted scalar it is "
                        "text, not a comment; move the comment outside the expression",
                        locate(text.index("#")), path)
    if "__" in text:
        i = text.index("__")
        raise ExprError("names with '__' (dunder) are not allowed", locate(i), path)


def parse_expr(
    text: str | int | float,
    loc: Loc,
    scope: Mapping[str, Symbol],
    *,
    expect: Type | None = None,
    path: str = "",
    locate: Callable[[int], Loc] | None = None,
    hints: Mapping[str, str] | None = None,
) -> Expr:
    """Parse, resolve and type-check one expression.

    Parameters
    ----------
    text : str or number
        The expression as written in the table (YAML numbers are accepted).
    loc : Loc
        Location of the first character of ``text`` in the file.
    scope : mapping of str to Symbol
        Names the expression may read.
    expect : {"num", "bool"}, optional
        Required type of the whole expression.
    path : str
        Dotted path of the element, for messages.
    locate : callable, optional
        Maps a character offset of ``text`` to its location in the file (for
        expressions written over several lines or quoted); default: ``loc``
        shifted by the offset.
    hints : mapping of str to str, optional
        Messages for names that exist but may not be read here (e.g. a constant
        defined later in the file, an input read by a constant).

    Examples
    --------
    >>> from baliza.rules.errors import Loc
    >>> e = parse_expr("2 * W + 30 deg", Loc("t", 1, 1), {"W": Symbol("W", "param")})
    >>> str(e), e.type
    ('2 * W + 30 * deg', 'num')
    """
    if isinstance(text, bool):
        return BoolLit(loc, text)
    if isinstance(text, (int, float)):
        value = float(text)
        if not math.isfinite(value):
            raise ExprError("number is not finite", loc, path)
        return Num(loc, value)
    at: Callable[[int], Loc] = locate if locate is not None else loc.shifted
    _prescan(text, at, path)
    src = _DEG.sub(lambda m: m.group(1)[:-1] + "*deg", text)
    try:
        tree = ast.parse(src.strip().replace("\n", " "), mode="eval")
    except SyntaxError as exc:
        body = src.strip()
        msg = exc.msg
        col = exc.offset or 0
        if col < 1 or col > len(body):  # the parser ran off the end
            col = len(body)
            if msg == "invalid syntax":
                msg = "the expression ends too early"
        offset = col - 1 + (len(src) - len(src.lstrip()))
        if "deg" in text and "invalid decimal literal" in msg:
            msg += " (write '30 deg' with a space, or '30*deg')"
        raise ExprError(f"syntax error: {msg}", at(offset), path) from None
    except (ValueError, MemoryError, RecursionError) as exc:
        raise ExprError(f"cannot parse expression: {exc}", loc, path) from None
    lead = len(src) - len(src.lstrip())
    builder = _Builder(at, scope, path, lead, hints if hints is not None else {})
    # constructs that are never allowed are named first, wherever they are
    # (a lambda or a comprehension is reported as such, not as a bad call)
    for sub in ast.walk(tree.body):
        hint = _FORBIDDEN_HINTS.get(type(sub))
        if hint is not None:
            raise builder.fail(hint, sub)
    expr = builder.build(tree.body)
    if builder.count > MAX_NODES:
        raise ExprError(f"expression has more than {MAX_NODES} nodes", loc, path)
    if expect is not None and expr.type != expect:
        raise ExprError(_type_msg(expect, expr.type), expr.loc, path)
    return expr


def _type_msg(expected: Type, got: Type) -> str:
    if expected == "num":
        return "expected a number here, got a condition (true/false)"
    return "expected a condition (true/false) here, got a number"


class _Builder:
    def __init__(self, locate: Callable[[int], Loc], scope: Mapping[str, Symbol], path: str,
                 lead: int, hints: Mapping[str, str]) -> None:
        self.locate = locate
        self.hints = hints
        self.scope = scope
        self.path = path
        self.lead = lead
        self.count = 0

    def loc(self, node: ast.AST) -> Loc:
        return self.locate(getattr(node, "col_offset", 0) + self.lead)

    def fail(self, msg: str, node: ast.AST) -> ExprError:
        return ExprError(msg, self.loc(node), self.path)

    def num(self, node: ast.expr, depth: int) -> Expr:
        e = self.build(node, depth)
        if e.type != "num":
            raise ExprError(_type_msg("num", e.type), e.loc, self.path)
        return e

    def cond(self, node: ast.expr, depth: int) -> Expr:
        e = self.build(node, depth)
        if e.type != "bool":
            raise ExprError(_type_msg("bool", e.type), e.loc, self.path)
        return e

    def build(self, node: ast.expr, depth: int = 0) -> Expr:
        """The typed tree of one ``ast`` node: an allow-list, one method per construct."""
        self.count += 1
        if depth > MAX_DEPTH:
            raise self.fail(f"expression nested too deeply (more than {MAX_DEPTH} levels)", node)
        if self.count > MAX_NODES:
            raise self.fail(f"expression has more than {MAX_NODES} nodes", node)
        d = depth + 1
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp):
            return self.unary(node, d)
        if isinstance(node, ast.BinOp):
            return self.binary(node, d)
        if isinstance(node, ast.BoolOp):
            bop: Literal["and", "or"] = "and" if isinstance(node.op, ast.And) else "or"
            return BoolOp(self.loc(node), bop, tuple(self.cond(v, d) for v in node.values))
        if isinstance(node, ast.Compare):
            return self.compare(node, d)
        if isinstance(node, ast.Call):
            return self.call(node, d)
        if isinstance(node, ast.IfExp):
            return self.if_else(node, d)
        hint = _FORBIDDEN_HINTS.get(type(node))
        if hint is None:
            hint = f"'{type(node).__name__}' is not allowed in expressions"
        raise self.fail(hint, node)

    def constant(self, node: ast.Constant) -> Expr:
        v, loc = node.value, self.loc(node)
        if isinstance(v, bool):
            raise self.fail("write true/false as 'true'/'false'", node)
        if isinstance(v, int):
            if abs(v) > 10**30:
                raise self.fail("number too large", node)
            return Num(loc, float(v))
        if isinstance(v, float):
            if not math.isfinite(v):
                raise self.fail("number is not finite", node)
            return Num(loc, v)
        if isinstance(v, complex):
            raise self.fail("complex numbers are not allowed", node)
        raise self.fail(f"{type(v).__name__} literals are not allowed in expressions", node)

    def unary(self, node: ast.UnaryOp, d: int) -> Expr:
        loc = self.loc(node)
        if isinstance(node.op, ast.Not):
            return Unary(loc, "not", self.cond(node.operand, d))
        if isinstance(node.op, ast.USub):
            inner = self.num(node.operand, d)
            if isinstance(inner, Num):
                return Num(loc, -inner.value)
            return Unary(loc, "-", inner)
        if isinstance(node.op, ast.UAdd):
            return self.num(node.operand, d)
        raise self.fail("bitwise operators are not allowed", node)

    def binary(self, node: ast.BinOp, d: int) -> Expr:
        loc = self.loc(node)
        op = _BINOPS.get(type(node.op))
        if op is None:
            raise self.fail(f"operator '{_op_text(node.op)}' is not allowed (use + - * / **)",
                            node)
        left = self.num(node.left, d)
        if op == "**":
            right = self.num(node.right, d)
            if not isinstance(right, Num) or not (
                right.value == 0.5
                or (right.value == int(right.value) and 0 <= right.value <= MAX_EXPONENT)
            ):
                raise ExprError(f"'**' needs a literal exponent 0..{MAX_EXPONENT} or 0.5 "
                                "(use sqrt() for roots)", right.loc, self.path)
            return Binary(loc, "**", left, right)
        return Binary(loc, op, left, self.num(node.right, d))  # type: ignore[arg-type]

    def compare(self, node: ast.Compare, d: int) -> Expr:
        """``a < b <= c`` as ``a < b and b <= c`` (each operand parsed once)."""
        parts: list[Expr] = []
        left_e = self.num(node.left, d)
        for cop, comp in zip(node.ops, node.comparators, strict=True):
            sym = _CMPOPS.get(type(cop))
            if sym is None:
                raise self.fail("'is' and 'in' are not allowed; use == and comparisons", node)
            right_e = self.num(comp, d)
            parts.append(Compare(left_e.loc, sym, left_e, right_e))  # type: ignore[arg-type]
            left_e = right_e
        return parts[0] if len(parts) == 1 else BoolOp(self.loc(node), "and", tuple(parts))

    def if_else(self, node: ast.IfExp, d: int) -> Expr:
        test = self.cond(node.test, d)
        body = self.build(node.body, d)
        orelse = self.build(node.orelse, d)
        if body.type != orelse.type:
            raise ExprError("both branches of 'if ... else' must have the same type",
                            orelse.loc, self.path)
        return Cond(self.loc(node), test, body, orelse)

    def name(self, node: ast.Name) -> Expr:
        ident = node.id
        if ident in ("true", "false"):
            return BoolLit(self.loc(node), ident == "true")
        if ident in CONSTANTS:
            return Name(self.loc(node), ident, "const")
        sym = self.scope.get(ident)
        if sym is None:
            if ident in self.hints:
                raise self.fail(self.hints[ident], node)
            if ident in FUNCTIONS:
                raise self.fail(f"'{ident}' is a function; call it as {ident}(...)", node)
            if ident.lower() in ("nan", "inf", "infinity"):
                raise self.fail("non-finite numbers are not allowed", node)
            known = [*self.scope, *CONSTANTS]
            raise self.fail(f"unknown name '{ident}'{did_you_mean(ident, known)}", node)
        return Name(self.loc(node), ident, sym.kind)

    def call(self, node: ast.Call, depth: int) -> Expr:
        if not isinstance(node.func, ast.Name):
            if isinstance(node.func, ast.Attribute):
                raise self.fail("attribute access (a.b) is not allowed", node.func)
            raise self.fail("only the built-in functions can be called", node)
        fname = node.func.id
        if fname not in FUNCTIONS:
            raise self.fail(
                f"unknown function '{fname}'{did_you_mean(fname, FUNCTIONS)}; "
                f"allowed: {', '.join(sorted(FUNCTIONS))}",
                node.func,
            )
        if node.keywords:
            raise self.fail("keyword arguments are not allowed", node)
        lo, hi = FUNCTIONS[fname]
        if not lo <= len(node.args) <= hi:
            want = str(lo) if lo == hi else f"{lo} to {hi}"
            noun = "argument" if want == "1" else "arguments"
            raise self.fail(f"{fname}() takes {want} {noun}, got {len(node.args)}", node)
        args = tuple(self.num(a, depth) for a in node.args)
        return Call(self.loc(node), fname, args)


def _op_text(op: ast.operator) -> str:
    return {
        ast.FloorDiv: "//",
        ast.Mod: "%",
        ast.MatMult: "@",
        ast.BitAnd: "&",
        ast.BitOr: "|",
        ast.BitXor: "^",
        ast.LShift: "<<",
        ast.RShift: ">>",
    }.get(type(op), type(op).__name__)


_PREC = {"or": 1, "and": 2, "not": 3, "cmp": 4, "+": 5, "-": 5, "*": 6, "/": 6, "neg": 7, "**": 8}


def unparse(e: Expr, parent: int = 0) -> str:
    """Readable source text of ``e`` (numbers of ``deg`` are shown as radians)."""
    if isinstance(e, Num):
        v = e.value
        text = repr(int(v)) if v == int(v) and abs(v) < 1e15 else repr(v)
        return f"({text})" if v < 0 and parent > 0 else text
    if isinstance(e, BoolLit):
        return "true" if e.value else "false"
    if isinstance(e, Name):
        return e.id
    if isinstance(e, Call):
        return f"{e.func}({', '.join(unparse(a) for a in e.args)})"
    if isinstance(e, Unary):
        p = _PREC["not"] if e.op == "not" else _PREC["neg"]
        text = f"not {unparse(e.operand, p)}" if e.op == "not" else f"-{unparse(e.operand, p)}"
    elif isinstance(e, Binary):
        p = _PREC[e.op]
        right_p = p + (0 if e.op == "**" else 1)
        left_p = p + 1 if e.op == "**" else p
        text = f"{unparse(e.left, left_p)} {e.op} {unparse(e.right, right_p)}"
    elif isinstance(e, Compare):
        p = _PREC["cmp"]
        text = f"{unparse(e.left, p + 1)} {e.op} {unparse(e.right, p + 1)}"
    elif isinstance(e, BoolOp):
        p = _PREC[e.op]
        text = f" {e.op} ".join(unparse(v, p + 1) for v in e.values)
    elif isinstance(e, Cond):
        p = 0
        text = f"{unparse(e.body, 1)} if {unparse(e.test, 1)} else {unparse(e.orelse, 1)}"
    else:  # pragma: no cover - exhaustive
        raise TypeError(type(e))
    return f"({text})" if p < parent else text
