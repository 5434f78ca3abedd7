"""Stage 3 of loading: the frozen model from a schema-valid node tree.

:func:`build_table` reads the sections in the order of the format, one reader
per section; expressions are parsed once (:func:`baliza.rules.expr.parse_expr`)
against the scope built so far, constants are evaluated in order, and every
problem is collected (an expression that fails to parse is replaced by a
placeholder, so the rest of the table is still checked).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping

from baliza.rules.errors import ExprError, Loc, RuleError, SemanticError, did_you_mean
from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.expr import (
    CONSTANTS,
    FUNCTIONS,
    BoolLit,
    Expr,
    Kind,
    Num,
    Symbol,
    Type,
    parse_expr,
)
from baliza.rules.model import (
    METRICS,
    OUTPUTS,
    Assignment,
    Constant,
    Criterion,
    Input,
    Invariant,
    Maneuver,
    OutputSpec,
    Register,
    State,
    Table,
    Transition,
)
from baliza.rules.yamlnode import MapNode, Node, ScalarNode, SeqNode


def _expr_loc(node: Node) -> Loc:
    """Where the text of an expression starts (inside quotes, below a block header)."""
    if isinstance(node, ScalarNode):
        return node.loc_at(0)
    return node.loc


_DECLARING = (("vehicle", "constant"), ("params", "constant"), ("derived", "constant"),
              ("inputs", "input"), ("registers", "register"))


_RESERVED = frozenset(CONSTANTS) | frozenset(FUNCTIONS) | frozenset(OUTPUTS) | frozenset(
    METRICS) | {"true", "false"}


class _Builder:
    """Stage 3 state: the scope grows as sections are read, errors accumulate."""

    def __init__(self, root: MapNode, file: str) -> None:
        self.root = root
        self.file = file
        self.errors: list[RuleError] = []
        self.constants: dict[str, float] = dict(CONSTANTS)
        self.symbols: dict[str, Symbol] = {}
        self.defined_at: dict[str, Loc] = {}
        # every name the file declares anywhere (first declaration), for the
        # messages about names that exist but cannot be read where they are used
        self.declared: dict[str, tuple[str, Loc]] = {}
        for section, kind in _DECLARING:
            node = root.get(section)
            if isinstance(node, MapNode):
                for key, _ in node.items:
                    self.declared.setdefault(str(key.value), (kind, key.loc))

    def hints(self, context: str, scope: Mapping[str, Symbol]) -> Mapping[str, str]:
        """Messages for names that are declared but not readable in ``context``.

        ``context`` is ``"constant"`` (vehicle, params, derived, ranges, initial
        values), ``"run"`` (state outputs, guards, assignments), ``"invariant"``
        or ``"acceptance"``. The mapping is computed per name when looked up, so
        parsing an expression costs no more with 3,000 declared names than with 30.
        """
        return _Hints(self, context, scope)

    def hint(self, name: str, context: str, scope: Mapping[str, Symbol]) -> str | None:
        """The message for one name of :meth:`hints`, or ``None``."""
        if name in scope:
            return None
        decl = self.declared.get(name)
        if decl is not None:
            kind, loc = decl
            if kind == "constant" and context == "constant":
                return (f"'{name}' is defined later, at line {loc.line}; vehicle constants, "
                        "params and derived values are evaluated in order and may only use "
                        "names defined above them")
            if context in ("constant", "acceptance") and kind in ("input", "register"):
                what = "constants, ranges and initial values" if context == "constant" else (
                    "acceptance criteria")
                return (f"'{name}' is {_kind_text(kind)} (line {loc.line}); {what} "
                        f"cannot read {kind}s")
        if context != "invariant" and name in OUTPUTS:
            return f"'{name}' is an output; only invariants can read outputs"
        if context != "acceptance" and name in METRICS:
            return f"'{name}' is a final-pose metric; only acceptance criteria can read it"
        return None

    def section(self, key: str) -> Node | None:
        return self.root.get(key)

    def expr(self, node: Node, scope: Mapping[str, Symbol], path: str, expect: Type,
             context: str = "run") -> Expr:
        assert isinstance(node, ScalarNode)
        loc = _expr_loc(node)
        text = node.value
        if isinstance(text, bool) and expect == "num":
            self.errors.append(ExprError(
                "expected a number here, got a condition (true/false)", loc, path))
            return Num(loc, 0.0)
        try:
            return parse_expr(text, loc, scope, expect=expect, path=path,  # type: ignore[arg-type]
                              locate=node.loc_at, hints=self.hints(context, scope))
        except RuleError as exc:
            self.errors.append(exc)
            return Num(loc, 0.0) if expect == "num" else BoolLit(loc, False)

    def value(self, node: Node, path: str) -> float:
        """A constant expression, evaluated now."""
        return self.constant(node, path)[1]

    def constant(self, node: Node, path: str) -> tuple[Expr, float]:
        """A constant expression and its value."""
        e = self.expr(node, self.symbols_of("param", "const"), path, "num", "constant")
        try:
            v = float(compile_scalar(e)(self.constants))
        except (EvalError, OverflowError) as exc:
            self.errors.append(ExprError(str(getattr(exc, "message", exc)), e.loc, path))
            return e, 0.0
        if not math.isfinite(v):
            self.errors.append(ExprError("value is not finite", e.loc, path))
            return e, 0.0
        return e, v

    def symbols_of(self, *kinds: str) -> Mapping[str, Symbol]:
        """A live view of the symbols of ``kinds`` (no copy: O(1) per expression)."""
        return _KindView(self.symbols, frozenset(kinds))

    def declare(self, name: str, kind: Kind, key: ScalarNode, path: str) -> bool:
        if name in _RESERVED:
            self.errors.append(SemanticError(
                f"'{name}' is a reserved name (built-in constant, function, output or metric)",
                key.loc, path))
            return False
        if name in self.symbols:
            first = self.defined_at[name]
            self.errors.append(SemanticError(
                f"'{name}' is already defined as {_kind_text(self.symbols[name].kind)} "
                f"at line {first.line}", key.loc, path))
            return False
        self.symbols[name] = Symbol(name, kind)
        self.defined_at[name] = key.loc
        return True

    def range_of(self, node: Node | None, path: str) -> tuple[float | None, float | None]:
        if node is None:
            return None, None
        assert isinstance(node, SeqNode)
        lo = self.value(node.items[0], f"{path}[0]")
        hi = self.value(node.items[1], f"{path}[1]")
        if lo > hi:
            self.errors.append(SemanticError(
                f"empty range: low {lo:g} is above high {hi:g}", node.loc, path))
        return lo, hi


class _KindView(Mapping[str, Symbol]):
    """The symbols of some kinds, looked up in the builder's growing symbol table."""

    def __init__(self, symbols: Mapping[str, Symbol], kinds: frozenset[str]) -> None:
        self._symbols = symbols
        self._kinds = kinds

    def __getitem__(self, name: str) -> Symbol:
        sym = self._symbols[name]
        if sym.kind not in self._kinds:
            raise KeyError(name)
        return sym

    def __iter__(self) -> Iterator[str]:
        return (n for n, s in self._symbols.items() if s.kind in self._kinds)

    def __len__(self) -> int:
        return sum(1 for _ in self)


class _Hints(Mapping[str, str]):
    """:meth:`_Builder.hints`, computed one name at a time."""

    def __init__(self, builder: _Builder, context: str, scope: Mapping[str, Symbol]) -> None:
        self._b, self._context, self._scope = builder, context, scope

    def __getitem__(self, name: str) -> str:
        msg = self._b.hint(name, self._context, self._scope)
        if msg is None:
            raise KeyError(name)
        return msg

    def __iter__(self) -> Iterator[str]:
        names = [*self._b.declared, *OUTPUTS, *METRICS]
        return (n for n in dict.fromkeys(names) if n in self)

    def __len__(self) -> int:
        return sum(1 for _ in self)


def _kind_text(kind: str) -> str:
    return {"param": "a constant", "input": "an input", "register": "a register"}.get(kind, kind)


def _text(node: Node | None) -> str:
    if isinstance(node, ScalarNode) and node.value is not None:
        return str(node.value)
    return ""


def _flag(node: MapNode, key: str) -> bool:
    v = node.get(key)
    return bool(isinstance(v, ScalarNode) and v.value is True)


def build_table(root: Node, file: str) -> tuple[Table, list[RuleError]]:
    """Stage 3: the frozen model from a schema-valid node tree, and the problems found.

    Expressions that fail to parse are reported and replaced by a placeholder,
    so every element is still checked. The sections are read in file-format
    order, each by its own reader; the scope grows as they are read (constants
    first, in order, then inputs and registers).
    """
    if not isinstance(root, MapNode):
        raise TypeError("build_table needs the schema-checked mapping of stage 2")
    b = _Builder(root, file)
    constants = _constants(b)
    inputs = _inputs(b)
    registers = _registers(b)
    outputs = _outputs(b)
    run_scope = b.symbols_of("param", "input", "register")
    states = _states(b, run_scope)
    transitions = _transitions(b, run_scope, {r.name for r in registers})
    table = Table(
        id=_text(root.get("table")),
        source=_text(root.get("source")),
        file=file,
        doc=_text(root.get("doc")),
        constants_decl=tuple(constants),
        inputs=tuple(inputs),
        registers=tuple(registers),
        outputs=tuple(outputs),
        states=tuple(states),
        transitions=tuple(transitions),
        invariants=tuple(_invariants(b, run_scope)),
        acceptance=tuple(_acceptance(b)),
        loc=root.loc,
        maneuver=_maneuver(b),
    )
    return table, b.errors


def _map(b: _Builder, section: str) -> MapNode | None:
    node = b.section(section)
    return node if isinstance(node, MapNode) else None


def _seq(b: _Builder, section: str) -> SeqNode | None:
    node = b.section(section)
    return node if isinstance(node, SeqNode) else None


def _constants(b: _Builder) -> list[Constant]:
    """vehicle, params, derived: evaluated in order, each seeing those before it."""
    constants: list[Constant] = []
    for section, kind in (("vehicle", "vehicle"), ("params", "param"), ("derived", "derived")):
        node = _map(b, section)
        if node is None:
            continue
        for key, val in node.items:
            name = str(key.value)
            path = f"{section}.{name}"
            e, value = b.constant(val, path)
            if b.declare(name, "param", key, path):
                b.constants[name] = value
                constants.append(Constant(name, kind, e, value, key.loc))
    return constants


def _inputs(b: _Builder) -> list[Input]:
    inputs: list[Input] = []
    node = _map(b, "inputs")
    for key, val in node.items if node is not None else ():
        if not isinstance(val, MapNode):
            continue
        name, path = str(key.value), f"inputs.{key.value}"
        lo, hi = b.range_of(val.get("range"), f"{path}.range")
        step_node = val.get("max_step")
        max_step = b.value(step_node, f"{path}.max_step") if step_node is not None else None
        if step_node is not None and max_step is not None and max_step < 0:
            b.errors.append(SemanticError("max_step must be >= 0", step_node.loc, path))
        if b.declare(name, "input", key, path):
            inputs.append(Input(name, float(lo or 0.0), float(hi or 0.0), _text(val.get("unit")),
                                max_step, key.loc, _text(val.get("doc"))))
    return inputs


def _registers(b: _Builder) -> list[Register]:
    registers: list[Register] = []
    node = _map(b, "registers")
    for key, val in node.items if node is not None else ():
        name, path = str(key.value), f"registers.{key.value}"
        if isinstance(val, MapNode):
            init_node = val.get("init")
            if init_node is None:
                continue  # the schema requires it; reported there
            init = b.value(init_node, f"{path}.init")
            lo, hi = b.range_of(val.get("range"), f"{path}.range")
            unit, doc = _text(val.get("unit")), _text(val.get("doc"))
        else:
            init, (lo, hi), unit, doc = b.value(val, path), (None, None), "", ""
        if lo is not None and hi is not None and not lo <= init <= hi:
            b.errors.append(SemanticError(
                f"initial value {init:g} is outside the range [{lo:g}, {hi:g}]", key.loc, path))
        if b.declare(name, "register", key, path):
            registers.append(Register(name, init, lo, hi, unit, key.loc, doc))
    return registers


def _outputs(b: _Builder) -> list[OutputSpec]:
    outputs: list[OutputSpec] = []
    node = _map(b, "outputs")
    for key, val in node.items if node is not None else ():
        if not isinstance(val, MapNode):
            continue
        path = f"outputs.{key.value}"
        lo, hi = b.range_of(val.get("range"), f"{path}.range")
        outputs.append(OutputSpec(str(key.value), float(lo or 0.0), float(hi or 0.0),
                                  _text(val.get("unit")), key.loc))
    return outputs


def _states(b: _Builder, run_scope: Mapping[str, Symbol]) -> list[State]:
    states: list[State] = []
    node = _map(b, "states")
    for key, val in node.items if node is not None else ():
        if not isinstance(val, MapNode):
            continue
        name, path = str(key.value), f"states.{key.value}"
        outs: dict[str, Expr] = {}
        out_locs: dict[str, Loc] = {}
        for out in OUTPUTS:
            onode = val.get(out)
            if onode is None:
                continue  # the schema requires both outputs; reported there
            outs[out] = b.expr(onode, run_scope, f"{path}.{out}", "num")
            out_locs[out] = onode.loc
        states.append(State(name, _flag(val, "initial"), _flag(val, "final"),
                            _flag(val, "complete"), outs, _text(val.get("step")),
                            _text(val.get("doc")), key.loc, out_locs))
    return states


def _transitions(b: _Builder, run_scope: Mapping[str, Symbol],
                 reg_names: set[str]) -> list[Transition]:
    transitions: list[Transition] = []
    node = _seq(b, "transitions")
    for i, item in enumerate(node.items if node is not None else ()):
        if not isinstance(item, MapNode):
            continue
        tid = _text(item.get("id"))
        path = f"transitions[{i}]({tid})" if tid else f"transitions[{i}]"
        guard_node = item.get("when")
        if guard_node is None:
            continue  # the schema requires it; reported there
        guard = b.expr(guard_node, run_scope, f"{path}.when", "bool")
        assigns = _assignments(b, item.get("set"), run_scope, reg_names, path)
        transitions.append(Transition(
            tid, _text(item.get("from")), _text(item.get("to")), guard, tuple(assigns),
            _text(item.get("step")), _text(item.get("doc")), item.loc, i, _expr_loc(guard_node)))
    return transitions


def _assignments(b: _Builder, set_node: Node | None, run_scope: Mapping[str, Symbol],
                 reg_names: set[str], path: str) -> list[Assignment]:
    """The ``set:`` of one transition, in the order written; assignments to
    anything but a declared register are reported and dropped."""
    assigns: list[Assignment] = []
    if not isinstance(set_node, MapNode):
        return assigns
    for key, val in set_node.items:
        reg = str(key.value)
        apath = f"{path}.set.{reg}"
        if reg not in reg_names:
            sym = b.symbols.get(reg)
            if sym is not None and sym.kind == "input":
                msg = f"cannot assign to '{reg}': it is an input (a sensor reading)"
            elif sym is not None:
                msg = f"cannot assign to '{reg}': it is a constant (vehicle/param/derived)"
            else:
                msg = (f"cannot assign to unknown register '{reg}'"
                       f"{did_you_mean(reg, reg_names)}; declare it under 'registers'")
            b.errors.append(SemanticError(msg, key.loc, apath))
            continue
        assigns.append(Assignment(reg, b.expr(val, run_scope, apath, "num"), key.loc))
    return assigns


def _invariants(b: _Builder, run_scope: Mapping[str, Symbol]) -> list[Invariant]:
    inv_scope = {**run_scope, **{o: Symbol(o, "output") for o in OUTPUTS}}
    invariants: list[Invariant] = []
    node = _seq(b, "invariants")
    for i, item in enumerate(node.items if node is not None else ()):
        enode = item.get("always") if isinstance(item, MapNode) else None
        if not isinstance(item, MapNode) or enode is None:
            continue
        iid = _text(item.get("id"))
        path = f"invariants[{i}]({iid})"
        in_node = item.get("in")
        in_states = (tuple(_text(s) for s in in_node.items)
                     if isinstance(in_node, SeqNode) else None)
        invariants.append(Invariant(iid, b.expr(enode, inv_scope, f"{path}.always", "bool",
                                                "invariant"),
                                    in_states, _text(item.get("doc")), item.loc))
    return invariants


def _acceptance(b: _Builder) -> list[Criterion]:
    acc_scope = {**b.symbols_of("param"), **{m: Symbol(m, "metric") for m in METRICS}}
    acceptance: list[Criterion] = []
    node = _seq(b, "acceptance")
    for i, item in enumerate(node.items if node is not None else ()):
        enode = item.get("require") if isinstance(item, MapNode) else None
        if not isinstance(item, MapNode) or enode is None:
            continue
        cid = _text(item.get("id"))
        e = b.expr(enode, acc_scope, f"acceptance[{i}]({cid}).require", "bool", "acceptance")
        acceptance.append(Criterion(cid, e, _text(item.get("doc")), item.loc))
    return acceptance


def _maneuver(b: _Builder) -> Maneuver | None:
    node = _map(b, "maneuver")
    if node is None:
        return None
    arcs_node = node.get("arcs")
    arcs = tuple(_text(a) for a in arcs_node.items) if isinstance(arcs_node, SeqNode) else ()
    return Maneuver(_text(node.get("start")), (arcs[0], arcs[1]),
                    _text(node.get("gap")), _text(node.get("lateral")), node.loc,
                    _text(node.get("length")))
