"""Staged loading of rule tables: read -> parse -> schema -> model -> semantics.

One function per stage; each stage reports *every* problem it finds, and a
later stage runs only on what the earlier ones accepted:

0. :func:`read_source` -- the file as text (missing, directory, too large,
   binary and non-UTF-8 files are refused with a clear message);
1. :func:`rules.yamlnode.parse_yaml` -- strict YAML 1.2 into positioned nodes;
2. :func:`rules.schema.check_schema` -- the JSON Schema of the format;
3. :func:`build_table` -- the frozen model: expressions parsed, names resolved,
   constants evaluated;
4. :func:`validate_table` -- consistency (states, initial/final, ids, domains).

:func:`load` runs them all and raises :class:`~rules.errors.RuleErrors`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Protocol, TypeVar

from baliza.rules.errors import (
    ExprError,
    FileError,
    Loc,
    RuleError,
    RuleErrors,
    SemanticError,
    did_you_mean,
)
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
from baliza.rules.schema import check_schema
from baliza.rules.yamlnode import MapNode, Node, ScalarNode, SeqNode, node_at, parse_yaml

MAX_FILE_BYTES = 1 << 20  # 1 MiB: far beyond any real table, small enough to read at once


def bundled_tables() -> dict[str, str]:
    """Names of the tables shipped with baliza -> their resource paths."""
    folder = resources.files("baliza.rules").joinpath("tables")
    out = {}
    for entry in folder.iterdir():
        if entry.name.endswith(".yaml"):
            out[entry.name[: -len(".yaml")]] = str(entry)
    return dict(sorted(out.items()))


def resolve_source(source: str | os.PathLike[str]) -> Path:
    """A path for ``source``: an existing path, or the name of a bundled table."""
    path = Path(source)
    if path.exists() or os.sep in str(source) or str(source).endswith((".yaml", ".yml")):
        return path
    tables = bundled_tables()
    if str(source) in tables:
        return Path(tables[str(source)])
    raise FileError(
        f"no such file or bundled table '{source}'{did_you_mean(str(source), tables)}; "
        f"bundled tables: {', '.join(tables)}",
        Loc(str(source), 1, 1),
    )


def read_source(source: str | os.PathLike[str]) -> tuple[str, str]:
    """Stage 0: ``(text, file name)`` of a rule file or bundled table name."""
    path = resolve_source(source)
    name = str(source)
    if str(path) != name:  # a bundled table: name the file, so editors and SARIF can open it
        try:
            name = os.path.relpath(path)
        except ValueError:  # another drive (Windows)
            name = str(path)
        if name.startswith(".."):
            name = str(path)
    loc = Loc(name, 1, 1)
    if not path.exists():
        raise FileError("no such file", loc)
    if path.is_dir():
        raise FileError("is a directory, not a rule file", loc)
    if not path.is_file():
        raise FileError("not a regular file", loc)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise FileError(f"file too large ({size} bytes; limit {MAX_FILE_BYTES} bytes)", loc)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise FileError(f"cannot read: {exc.strerror}", loc) from None
    if len(data) > MAX_FILE_BYTES:
        raise FileError(f"file too large (limit {MAX_FILE_BYTES} bytes)", loc)
    if b"\x00" in data:
        line = data[: data.index(b"\x00")].count(b"\n") + 1
        raise FileError("binary file (contains NUL bytes), not a YAML rule table",
                        Loc(name, line, 1))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[: exc.start]
        line = before.count(b"\n") + 1
        col = exc.start - (before.rfind(b"\n") + 1) + 1
        raise FileError(
            f"not UTF-8 text (byte 0x{data[exc.start]:02x}); save the file as UTF-8",
            Loc(name, line, col),
        ) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    return text, name


def load(source: str | os.PathLike[str]) -> Table:
    """Load and validate a rule table from a path or a bundled name.

    Raises
    ------
    RuleErrors
        With every problem found, sorted by location.

    Examples
    --------
    >>> table = load("paper")
    >>> table.initial.name
    'SEARCH'
    """
    try:
        text, name = read_source(source)
    except RuleError as exc:
        raise RuleErrors([exc]) from None
    return load_text(text, name)


def load_text(text: str, file: str = "<string>") -> Table:
    """Load and validate a rule table from text (see :func:`load`)."""
    try:
        root = parse_yaml(text, file)
    except RuleError as exc:
        raise RuleErrors([exc]) from None
    schema_errors = check_schema(root)
    if schema_errors:
        raise RuleErrors(list(schema_errors))
    table, errors = build_table(root, file)
    errors.extend(validate_table(table, root))
    if errors:
        raise RuleErrors(errors)
    return table


def collect_errors(source: str | os.PathLike[str]) -> list[RuleError]:
    """Every problem of ``source`` (empty when it loads); never raises for bad input."""
    try:
        load(source)
    except RuleErrors as exc:
        return list(exc.errors)
    return []


# --------------------------------------------------------------------------- stage 3


def _expr_loc(node: Node) -> Loc:
    """Where the text of an expression starts (inside quotes, below a block header)."""
    if isinstance(node, ScalarNode):
        return node.loc_at(0)
    return node.loc


_DECLARING = (("vehicle", "constant"), ("params", "constant"), ("derived", "constant"),
              ("inputs", "input"), ("registers", "register"))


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

    def hints(self, context: str, scope: Mapping[str, Symbol]) -> dict[str, str]:
        """Messages for names that are declared but not readable in ``context``.

        ``context`` is ``"constant"`` (vehicle, params, derived, ranges, initial
        values), ``"run"`` (state outputs, guards, assignments), ``"invariant"``
        or ``"acceptance"``.
        """
        out: dict[str, str] = {}
        for name, (kind, loc) in self.declared.items():
            if name in scope:
                continue
            if kind == "constant" and context == "constant":
                out[name] = (
                    f"'{name}' is defined later, at line {loc.line}; vehicle constants, params "
                    "and derived values are evaluated in order and may only use names defined "
                    "above them")
            elif context in ("constant", "acceptance") and kind in ("input", "register"):
                what = "constants, ranges and initial values" if context == "constant" else (
                    "acceptance criteria")
                out[name] = (f"'{name}' is {_kind_text(kind)} (line {loc.line}); {what} "
                             f"cannot read {kind}s")
        if context != "invariant":
            for o in OUTPUTS:
                out.setdefault(o, f"'{o}' is an output; only invariants can read outputs")
        if context != "acceptance":
            for m in METRICS:
                out.setdefault(m, f"'{m}' is a final-pose metric; only acceptance criteria "
                                  "can read it")
        return out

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

    def symbols_of(self, *kinds: str) -> dict[str, Symbol]:
        return {n: s for n, s in self.symbols.items() if s.kind in kinds}

    def declare(self, name: str, kind: Kind, key: ScalarNode, path: str) -> bool:
        reserved = set(CONSTANTS) | set(FUNCTIONS) | set(OUTPUTS) | set(METRICS) | {"true", "false"}
        if name in reserved:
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
    so every element is still checked.
    """
    assert isinstance(root, MapNode)
    b = _Builder(root, file)
    constants: list[Constant] = []

    # vehicle, params, derived: evaluated in order, each seeing those before it
    for section, kind in (("vehicle", "vehicle"), ("params", "param"), ("derived", "derived")):
        node = b.section(section)
        if not isinstance(node, MapNode):
            continue
        for key, val in node.items:
            name = str(key.value)
            path = f"{section}.{name}"
            e, value = b.constant(val, path)
            if b.declare(name, "param", key, path):
                b.constants[name] = value
                constants.append(Constant(name, kind, e, value, key.loc))

    inputs: list[Input] = []
    node = b.section("inputs")
    assert isinstance(node, MapNode)
    for key, val in node.items:
        assert isinstance(val, MapNode)
        name, path = str(key.value), f"inputs.{key.value}"
        lo, hi = b.range_of(val.get("range"), f"{path}.range")
        step_node = val.get("max_step")
        max_step = b.value(step_node, f"{path}.max_step") if step_node is not None else None
        if max_step is not None and max_step < 0:
            b.errors.append(SemanticError("max_step must be >= 0", step_node.loc, path))  # type: ignore[union-attr]
        if b.declare(name, "input", key, path):
            inputs.append(Input(name, float(lo or 0.0), float(hi or 0.0), _text(val.get("unit")),
                                max_step, key.loc, _text(val.get("doc"))))

    registers: list[Register] = []
    node = b.section("registers")
    if isinstance(node, MapNode):
        for key, val in node.items:
            name, path = str(key.value), f"registers.{key.value}"
            if isinstance(val, MapNode):
                init_node = val.get("init")
                assert init_node is not None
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

    outputs: list[OutputSpec] = []
    node = b.section("outputs")
    assert isinstance(node, MapNode)
    for key, val in node.items:
        assert isinstance(val, MapNode)
        path = f"outputs.{key.value}"
        lo, hi = b.range_of(val.get("range"), f"{path}.range")
        outputs.append(OutputSpec(str(key.value), float(lo or 0.0), float(hi or 0.0),
                                  _text(val.get("unit")), key.loc))

    run_scope = b.symbols_of("param", "input", "register")
    states: list[State] = []
    node = b.section("states")
    assert isinstance(node, MapNode)
    for key, val in node.items:
        assert isinstance(val, MapNode)
        name, path = str(key.value), f"states.{key.value}"
        outs: dict[str, Expr] = {}
        out_locs: dict[str, Loc] = {}
        for out in OUTPUTS:
            onode = val.get(out)
            assert onode is not None
            outs[out] = b.expr(onode, run_scope, f"{path}.{out}", "num")
            out_locs[out] = onode.loc
        states.append(State(name, _flag(val, "initial"), _flag(val, "final"),
                            _flag(val, "complete"), outs, _text(val.get("step")),
                            _text(val.get("doc")), key.loc, out_locs))

    transitions: list[Transition] = []
    node = b.section("transitions")
    assert isinstance(node, SeqNode)
    reg_names = {r.name for r in registers}
    for i, item in enumerate(node.items):
        assert isinstance(item, MapNode)
        path = f"transitions[{i}]"
        tid = _text(item.get("id"))
        path = f"transitions[{i}]({tid})" if tid else path
        guard_node = item.get("when")
        assert guard_node is not None
        guard = b.expr(guard_node, run_scope, f"{path}.when", "bool")
        assigns: list[Assignment] = []
        set_node = item.get("set")
        if isinstance(set_node, MapNode):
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
        transitions.append(Transition(
            tid, _text(item.get("from")), _text(item.get("to")), guard, tuple(assigns),
            _text(item.get("step")), _text(item.get("doc")), item.loc, i, _expr_loc(guard_node)))

    inv_scope = {**run_scope, **{o: Symbol(o, "output") for o in OUTPUTS}}
    invariants: list[Invariant] = []
    node = b.section("invariants")
    if isinstance(node, SeqNode):
        for i, item in enumerate(node.items):
            assert isinstance(item, MapNode)
            iid = _text(item.get("id"))
            path = f"invariants[{i}]({iid})"
            enode = item.get("always")
            assert enode is not None
            in_node = item.get("in")
            in_states = (tuple(_text(s) for s in in_node.items)
                         if isinstance(in_node, SeqNode) else None)
            invariants.append(Invariant(iid, b.expr(enode, inv_scope, f"{path}.always", "bool",
                                                    "invariant"),
                                        in_states, _text(item.get("doc")), item.loc))

    acc_scope = {**b.symbols_of("param"), **{m: Symbol(m, "metric") for m in METRICS}}
    acceptance: list[Criterion] = []
    node = b.section("acceptance")
    if isinstance(node, SeqNode):
        for i, item in enumerate(node.items):
            assert isinstance(item, MapNode)
            cid = _text(item.get("id"))
            enode = item.get("require")
            assert enode is not None
            e = b.expr(enode, acc_scope, f"acceptance[{i}]({cid}).require", "bool",
                       "acceptance")
            acceptance.append(Criterion(cid, e, _text(item.get("doc")), item.loc))

    maneuver = None
    node = b.section("maneuver")
    if isinstance(node, MapNode):
        arcs_node = node.get("arcs")
        arcs = tuple(_text(a) for a in arcs_node.items) if isinstance(arcs_node, SeqNode) else ()
        maneuver = Maneuver(_text(node.get("start")), (arcs[0], arcs[1]),
                            _text(node.get("gap")), _text(node.get("lateral")), node.loc,
                            _text(node.get("length")))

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
        invariants=tuple(invariants),
        acceptance=tuple(acceptance),
        loc=root.loc,
        maneuver=maneuver,
    )
    return table, b.errors


# --------------------------------------------------------------------------- stage 4


def validate_table(table: Table, root: Node | None = None) -> list[RuleError]:
    """Stage 4: consistency of a built table (all problems, each at its line)."""
    errors: list[RuleError] = []
    names = [s.name for s in table.states]
    initial = [s for s in table.states if s.initial]
    states_loc = table.loc
    if isinstance(root, MapNode):
        key = root.key_node("states")
        if key is not None:
            states_loc = key.loc
    if not initial:
        errors.append(SemanticError(
            "no initial state: mark exactly one state with 'initial: true'", states_loc, "states"))
    elif len(initial) > 1:
        lines = ", ".join(str(s.loc.line) for s in initial)
        for s in initial[1:]:
            errors.append(SemanticError(
                f"more than one initial state ({', '.join(x.name for x in initial)} at lines "
                f"{lines}); exactly one is allowed", s.loc, f"states.{s.name}.initial"))
    for s in table.states:
        if s.initial and s.final:
            errors.append(SemanticError(
                "a state cannot be both initial and final", s.loc, f"states.{s.name}"))
    if not any(s.final for s in table.states):
        errors.append(SemanticError(
            "no final state: mark the state that ends the maneuver with 'final: true'",
            states_loc, "states"))

    errors += _duplicate_ids(table.transitions, "transition",
                             lambda t: f"transitions[{t.index}]({t.id})")
    errors += _duplicate_ids(table.invariants, "invariant", lambda i: f"invariants({i.id})")
    errors += _duplicate_ids(table.acceptance, "acceptance", lambda c: f"acceptance({c.id})")
    final_names = {s.name for s in table.states if s.final}
    for t in table.transitions:
        path = f"transitions[{t.index}]({t.id})"
        for end, label in ((t.source, "from"), (t.target, "to")):
            if end not in names:
                where = t.loc
                if isinstance(root, MapNode):
                    where = node_at(root, ["transitions", t.index, label]).loc
                errors.append(SemanticError(
                    f"unknown state '{end}' in '{label}'{did_you_mean(end, names)}; "
                    f"states: {', '.join(names)}", where, f"{path}.{label}"))
        if t.source in final_names:
            errors.append(SemanticError(
                f"final state '{t.source}' cannot have outgoing transitions", t.loc, path))
        assigned: dict[str, Loc] = {}
        for a in t.assignments:
            if a.register in assigned:
                errors.append(SemanticError(
                    f"register '{a.register}' assigned twice in one transition",
                    a.loc, f"{path}.set.{a.register}"))
            assigned[a.register] = a.loc
    for inv in table.invariants:
        for sname in inv.states or ():
            if sname not in names:
                errors.append(SemanticError(
                    f"unknown state '{sname}'{did_you_mean(sname, names)}", inv.loc,
                    f"invariants({inv.id}).in"))
    m = table.maneuver
    if m is not None:
        ids = {t.id for t in table.transitions}
        regs = {r.name for r in table.registers}
        if m.start not in ids:
            errors.append(SemanticError(
                f"unknown transition '{m.start}'{did_you_mean(m.start, ids)}", m.loc,
                "maneuver.start"))
        for arc in m.arcs:
            if arc not in names:
                errors.append(SemanticError(
                    f"unknown state '{arc}'{did_you_mean(arc, names)}", m.loc, "maneuver.arcs"))
        for role, reg in (("gap", m.gap), ("lateral", m.lateral), ("length", m.planned)):
            if reg not in regs:
                errors.append(SemanticError(
                    f"unknown register '{reg}'{did_you_mean(reg, regs)}", m.loc,
                    f"maneuver.{role}"))
    return errors


class _HasId(Protocol):
    @property
    def id(self) -> str: ...

    @property
    def loc(self) -> Loc: ...


_T = TypeVar("_T", bound=_HasId)


def _duplicate_ids(items: Sequence[_T], what: str,
                   path: Callable[[_T], str]) -> list[RuleError]:
    """One error per repeated id, naming the line of its first use."""
    first: dict[str, _T] = {}
    out: list[RuleError] = []
    for item in items:
        seen = first.setdefault(item.id, item)
        if seen is not item:
            out.append(SemanticError(
                f"duplicate {what} id '{item.id}' (first used at line {seen.loc.line})",
                item.loc, path(item)))
    return out

