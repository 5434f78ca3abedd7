"""Staged loading of rule tables: read -> parse -> schema -> model -> semantics.

One function per stage; each stage reports *every* problem it finds, and a
later stage runs only on what the earlier ones accepted:

0. :func:`read_source` -- the file as text (missing, directory, too large,
   binary and non-UTF-8 files are refused with a clear message);
1. :func:`rules.yamlnode.parse_yaml` -- strict YAML 1.2 into positioned nodes;
2. :func:`rules.schema.check_schema` -- the JSON Schema of the format;
3. :func:`baliza.rules.build.build_table` -- the frozen model: expressions parsed, names resolved,
   constants evaluated;
4. :func:`validate_table` -- consistency (states, initial/final, ids, domains).

:func:`load` runs them all and raises :class:`~rules.errors.RuleErrors`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Protocol, TypeVar

from baliza.rules.build import build_table
from baliza.rules.errors import (
    FileError,
    Loc,
    RuleError,
    RuleErrors,
    SemanticError,
    did_you_mean,
)
from baliza.rules.expr import Num
from baliza.rules.model import (
    Table,
)
from baliza.rules.schema import check_schema
from baliza.rules.yamlnode import MapNode, Node, node_at, parse_yaml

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
    # an element whose expression failed holds a placeholder value: judging it
    # again would only repeat the first error in other words
    failed = {e.path for e in errors}
    errors.extend(e for e in validate_table(table, root) if e.path not in failed)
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


# --------------------------------------------------------------------------- stage 4


def validate_table(table: Table, root: Node | None = None) -> list[RuleError]:
    """Stage 4: consistency of a built table (all problems, each at its line)."""
    errors = _state_errors(table, root)
    errors += _duplicate_ids(table.transitions, "transition",
                             lambda t: f"transitions[{t.index}]({t.id})")
    errors += _duplicate_ids(table.invariants, "invariant", lambda i: f"invariants({i.id})")
    errors += _duplicate_ids(table.acceptance, "acceptance", lambda c: f"acceptance({c.id})")
    errors += _transition_errors(table, root)
    names = [s.name for s in table.states]
    for inv in table.invariants:
        for sname in inv.states or ():
            if sname not in names:
                errors.append(SemanticError(
                    f"unknown state '{sname}'{did_you_mean(sname, names)}", inv.loc,
                    f"invariants({inv.id}).in"))
    errors += _vehicle_errors(table)
    errors += _maneuver_errors(table)
    return errors


def _state_errors(table: Table, root: Node | None) -> list[RuleError]:
    """Exactly one initial state, at least one final one, none both."""
    errors: list[RuleError] = []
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
    return errors


def _transition_errors(table: Table, root: Node | None) -> list[RuleError]:
    """Known end states, no way out of a final state, each register set once."""
    errors: list[RuleError] = []
    names = [s.name for s in table.states]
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
    return errors


def _maneuver_errors(table: Table) -> list[RuleError]:
    """The roles of the ``maneuver`` section name a transition, two distinct arc
    states and registers that exist."""
    errors: list[RuleError] = []
    names = [s.name for s in table.states]
    m = table.maneuver
    if m is not None:
        if len(m.arcs) == 2 and m.arcs[0] == m.arcs[1]:
            errors.append(SemanticError(
                f"the two arcs of the S must be two different states (both are '{m.arcs[0]}')",
                m.loc, "maneuver.arcs"))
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


def _vehicle_errors(table: Table) -> list[RuleError]:
    """The vehicle must be a car the simulator and the geometry can build: W, L, l > 0
    [mm], 0 <= b < L, the front axle inside the body (l <= L - b), 0 < theta_max < 90 deg."""
    errors: list[RuleError] = []
    vehicle = {c.name: c for c in table.constants_decl if c.kind == "vehicle"}

    def bad(name: str, msg: str) -> None:
        errors.append(SemanticError(msg, vehicle[name].loc, f"vehicle.{name}"))

    for name in ("W", "L", "l", "v_max"):
        if name in vehicle and not vehicle[name].value > 0:
            bad(name, f"{name} must be > 0, got {vehicle[name].value:g}")
    if "b" in vehicle and "L" in vehicle:
        b, length = vehicle["b"].value, vehicle["L"].value
        if not 0 <= b < length:
            bad("b", f"b (rear axle to rear bumper) must be in [0, L) = [0, {length:g}), got {b:g}")
        elif "l" in vehicle and vehicle["l"].value > length - b:
            bad("l", f"l = {vehicle['l'].value:g} puts the front axle outside the body: it must "
                f"be at most L - b = {length - b:g}")
    if "theta_max" in vehicle:
        th = vehicle["theta_max"].value
        if not 0 < th < math.pi / 2:
            hint = ""
            if isinstance(vehicle["theta_max"].expr, Num) and 1 <= th < 90:
                # a bare number that reads well in degrees
                hint = f" (did you mean {th:g} deg?)"
            bad("theta_max", f"theta_max must be in (0, 90 deg), got {th:g} rad = "
                f"{math.degrees(th):g} deg{hint}")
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

