"""Pairing the two tables and listing what changed in their declarations and structure.

States pair by name and transitions by id. An unpaired state of OLD and one of
NEW with the same flags, the same output expressions and the same outgoing
guards are reported as *renamed* and paired; so are two unpaired transitions
that leave paired states for paired states with the same guard and assignments.
A paired transition whose priority (its position among the transitions of its
state) or source state changed is reported as *moved*. Expressions are compared
by their parsed trees (printed canonically), so comments, key order, layout and
``doc`` texts never count as changes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from baliza.rules.errors import Loc
from baliza.rules.expr import Expr, Name
from baliza.rules.model import OUTPUTS, State, Table, Transition
from baliza.rules.yamlnode import MapNode, Node, SeqNode, node_at
from baliza.verify.diff.model import Change
from baliza.verify.diff.source import Side
from baliza.verify.results import Location


@dataclass
class Pairing:
    """Which state and transition of OLD is which of NEW.

    ``states``/``transitions`` map OLD names/ids to NEW ones; the renamed ones are
    also in ``renamed_states``/``renamed_transitions``."""

    states: dict[str, str] = field(default_factory=dict)
    transitions: dict[str, str] = field(default_factory=dict)
    renamed_states: dict[str, str] = field(default_factory=dict)
    renamed_transitions: dict[str, str] = field(default_factory=dict)

    def new_state(self, old: str | None) -> str | None:
        return None if old is None else self.states.get(old)

    def new_transition(self, old: str | None) -> str | None:
        return None if old is None else self.transitions.get(old)


def canon(e: Expr) -> str:
    """The canonical text of an expression (layout-free)."""
    return str(e)


def _outgoing_sig(t: Table, state: str) -> tuple[tuple[str, str], ...]:
    return tuple((canon(tr.guard), ";".join(f"{a.register}={canon(a.expr)}"
                                             for a in tr.assignments))
                 for tr in t.outgoing(state))


def _state_sig(t: Table, name: str) -> tuple[Any, ...]:
    s = t.state(name)
    return (s.initial, s.final, s.complete, tuple(canon(s.outputs[o]) for o in OUTPUTS),
            _outgoing_sig(t, name))


def pair(old: Table, new: Table) -> Pairing:
    """Pair the states and transitions of ``old`` and ``new`` (see the module docstring)."""
    p = Pairing()
    new_states = [s.name for s in new.states]
    for s in old.states:
        if s.name in new_states:
            p.states[s.name] = s.name
    lone_old: list[str] = [s.name for s in old.states if s.name not in p.states]
    lone_new = [n for n in new_states if n not in p.states.values()]
    for o in lone_old:
        sig = _state_sig(old, o)
        hits = [n for n in lone_new if _state_sig(new, n) == sig]
        if len(hits) == 1 and sum(_state_sig(old, x) == sig for x in lone_old) == 1:
            p.states[o] = p.renamed_states[o] = hits[0]
            lone_new.remove(hits[0])
    new_ids = {t.id for t in new.transitions}
    for t in old.transitions:
        if t.id in new_ids:
            p.transitions[t.id] = t.id
    lone_t = [t for t in new.transitions if t.id not in p.transitions.values()]

    def tsig(tr: Transition, states: Callable[[str], str | None]) -> tuple[Any, ...]:
        return (states(tr.source), states(tr.target), canon(tr.guard),
                tuple((a.register, canon(a.expr)) for a in tr.assignments))

    for t in old.transitions:
        if t.id in p.transitions:
            continue
        sig = tsig(t, p.new_state)
        same = [u for u in lone_t if tsig(u, lambda n: n) == sig]
        if len(same) == 1:
            p.transitions[t.id] = p.renamed_transitions[t.id] = same[0].id
            lone_t.remove(same[0])
    return p


# ------------------------------------------------------------------ locations
def loc_of(loc: Loc | None) -> Location | None:
    return None if loc is None else Location.of(loc)


def output_loc(state: State, output: str) -> Loc:
    """Where the expression of ``output`` of ``state`` is written."""
    return state.output_locs.get(output, state.outputs[output].loc)


def key_loc(side: Side, path: Sequence[str | int]) -> Location | None:
    """The location of the YAML node at ``path`` (the deepest one that exists)."""
    node: Node = node_at(side.root, list(path))
    return Location.of(node.loc)


def transition_key_loc(side: Side, tr: Transition, key: str) -> Location:
    """The line of ``key`` (``to``, ``from``, ``when``) of a transition."""
    root = side.root
    if isinstance(root, MapNode):
        seq = root.get("transitions")
        if isinstance(seq, SeqNode) and tr.index < len(seq.items):
            item = seq.items[tr.index]
            if isinstance(item, MapNode) and item.get(key) is not None:
                return Location.of(node_at(item, [key]).loc)
    return Location.of(tr.loc)


# ------------------------------------------------------------------ changes
def _num(v: float | None, unit: str = "") -> str:
    if v is None:
        return "none"
    s = f"{v:.10g}"
    return f"{s} {unit}".strip() if unit else s


def _constant_text(t: Table, name: str) -> str:
    c = next(c for c in t.constants_decl if c.name == name)
    unit = ""
    from baliza.rules.model import VEHICLE_KEYS

    if c.kind == "vehicle":
        unit = VEHICLE_KEYS.get(name, "")
    expr = canon(c.expr)
    value = _num(c.value, unit)
    return value if expr == f"{c.value:g}" or expr == _num(c.value) else f"{expr} = {value}"


def _same_constant(old: Table, new: Table, name: str, memo: dict[str, bool]) -> bool:
    if name in memo:
        return memo[name]
    memo[name] = False  # no cycles in a loaded table; guards the recursion anyway
    a = next((c for c in old.constants_decl if c.name == name), None)
    b = next((c for c in new.constants_decl if c.name == name), None)
    ok = (a is not None and b is not None and a.value == b.value
          and canon(a.expr) == canon(b.expr))
    if ok and a is not None:
        ok = all(_same_constant(old, new, n.id, memo) for n in a.expr.walk()
                 if isinstance(n, Name) and n.kind == "param")
    memo[name] = ok
    return ok


def same_constants(old: Table, new: Table) -> list[str]:
    """Constants defined alike in both tables (same definition, recursively, and the
    same float value): one z3 term serves both."""
    memo: dict[str, bool] = {}
    return [c.name for c in old.constants_decl if _same_constant(old, new, c.name, memo)]


def _range(lo: float | None, hi: float | None, unit: str) -> str:
    return f"[{_num(lo)}, {_num(hi)}] {unit}".strip()


def declaration_changes(o: Side, n: Side) -> list[Change]:
    """Vehicle, params, derived constants, inputs, registers and outputs that differ."""
    old, new = o.table, n.table
    out: list[Change] = []
    for kind, section in (("vehicle", "vehicle"), ("param", "params"), ("derived", "derived")):
        a = {c.name: c for c in old.constants_decl if c.kind == kind}
        b = {c.name: c for c in new.constants_decl if c.kind == kind}
        for name in list(a) + [k for k in b if k not in a]:
            ca, cb = a.get(name), b.get(name)
            ta = _constant_text(old, name) if ca else None
            tb = _constant_text(new, name) if cb else None
            if ta == tb and ca is not None and cb is not None and ca.value == cb.value:
                continue
            out.append(Change(section, name, "added" if ca is None else "removed"
                              if cb is None else "changed", ta, tb,
                              loc_of(ca.loc) if ca else None, loc_of(cb.loc) if cb else None))

    def text_input(t: Table, name: str) -> str:
        i = t.input(name)
        step = f", max_step {_num(i.max_step)}" if i.max_step is not None else ""
        return _range(i.lo, i.hi, i.unit) + step

    def text_register(t: Table, name: str) -> str:
        r = t.register(name)
        return f"init {_num(r.init)}, range {_range(r.lo, r.hi, r.unit)}"

    def text_output(t: Table, name: str) -> str:
        s = t.output(name)
        return _range(s.lo, s.hi, s.unit)

    groups: list[tuple[str, list[str], list[str], Callable[[Table, str], str],
                       Callable[[Table, str], Loc]]] = [
        ("inputs", [i.name for i in old.inputs], [i.name for i in new.inputs], text_input,
         lambda t, x: t.input(x).loc),
        ("registers", [r.name for r in old.registers], [r.name for r in new.registers],
         text_register, lambda t, x: t.register(x).loc),
        ("outputs", [s.name for s in old.outputs], [s.name for s in new.outputs], text_output,
         lambda t, x: t.output(x).loc),
    ]
    for section, na, nb, text, where in groups:
        for name in na + [x for x in nb if x not in na]:
            ta = text(old, name) if name in na else None
            tb = text(new, name) if name in nb else None
            if ta == tb:
                continue
            out.append(Change(section, name, "added" if ta is None else "removed"
                              if tb is None else "changed", ta, tb,
                              loc_of(where(old, name)) if ta else None,
                              loc_of(where(new, name)) if tb else None))
    return out


def _flags(t: Table, name: str) -> str:
    s = t.state(name)
    flags = [f for f, on in (("initial", s.initial), ("final", s.final),
                             ("complete", s.complete)) if on]
    return ", ".join(flags) or "no flags"


def structure_changes(o: Side, n: Side, p: Pairing) -> list[Change]:
    """States and transitions added, removed, renamed, moved, or edited (as text)."""
    old, new = o.table, n.table
    out: list[Change] = []
    paired_new = set(p.states.values())
    for s in old.states:
        if s.name not in p.states:
            out.append(Change("states", s.name, "removed", _flags(old, s.name), None,
                              loc_of(s.loc), loc_of(new.loc)))
            continue
        m = p.states[s.name]
        ns = new.state(m)
        if m != s.name:
            out.append(Change("states", s.name, "renamed", s.name, m, loc_of(s.loc),
                              loc_of(ns.loc)))
        if _flags(old, s.name) != _flags(new, m):
            flag = next((f for f in ("complete", "final", "initial")
                         if getattr(s, f) != getattr(ns, f)), "")
            out.append(Change("states", f"{m}.{flag}" if flag else m, "changed",
                              _flags(old, s.name), _flags(new, m), loc_of(s.loc),
                              key_loc(n, ["states", m, flag]) if flag else loc_of(ns.loc)))
        for o_name in OUTPUTS:
            a, b = canon(s.outputs[o_name]), canon(ns.outputs[o_name])
            if a != b:
                out.append(Change("states", f"{m}.{o_name}", "edited", a, b,
                                  loc_of(output_loc(s, o_name)),
                                  loc_of(output_loc(ns, o_name))))
    for s in new.states:
        if s.name not in paired_new:
            out.append(Change("states", s.name, "added", None, _flags(new, s.name), None,
                              loc_of(s.loc)))
    paired_t = set(p.transitions.values())
    for t in old.transitions:
        if t.id not in p.transitions:
            where = new.loc
            src = p.new_state(t.source)
            if src is not None:
                where = new.state(src).loc
            out.append(Change("transitions", t.id, "removed",
                              f"{t.source} -> {t.target} when {canon(t.guard)}", None,
                              loc_of(t.guard_loc), loc_of(where)))
            continue
        u = new.transition(p.transitions[t.id])
        out += _transition_edits(o, n, p, t, u)
    for u in new.transitions:
        if u.id not in paired_t:
            out.append(Change("transitions", u.id, "added", None,
                              f"{u.source} -> {u.target} when {canon(u.guard)}", None,
                              loc_of(u.guard_loc)))
    return out


def _transition_edits(o: Side, n: Side, p: Pairing, t: Transition,
                      u: Transition) -> list[Change]:
    old, new = o.table, n.table
    out: list[Change] = []
    if u.id != t.id:
        out.append(Change("transitions", t.id, "renamed", t.id, u.id, loc_of(t.loc),
                          loc_of(u.loc)))
    if p.new_state(t.source) != u.source:
        out.append(Change("transitions", u.id, "moved", f"from {t.source}",
                          f"from {u.source}", transition_key_loc(o, t, "from"),
                          transition_key_loc(n, u, "from")))
    else:
        pa = [x.id for x in old.outgoing(t.source)].index(t.id) + 1
        pb = [x.id for x in new.outgoing(u.source)].index(u.id) + 1
        if pa != pb:
            out.append(Change("transitions", u.id, "moved", f"priority {pa} in {t.source}",
                              f"priority {pb} in {u.source}", loc_of(t.loc), loc_of(u.loc)))
    if p.new_state(t.target) != u.target:
        out.append(Change("transitions", f"{u.id}.to", "edited", t.target, u.target,
                          transition_key_loc(o, t, "to"), transition_key_loc(n, u, "to")))
    if canon(t.guard) != canon(u.guard):
        out.append(Change("transitions", f"{u.id}.when", "edited", canon(t.guard),
                          canon(u.guard), loc_of(t.guard_loc), loc_of(u.guard_loc)))
    sa = [(a.register, canon(a.expr)) for a in t.assignments]
    sb = [(a.register, canon(a.expr)) for a in u.assignments]
    if sa != sb:
        la = {a.register: a.loc for a in t.assignments}
        lb = {a.register: a.loc for a in u.assignments}
        da, db = dict(sa), dict(sb)
        regs = [r for r, _ in sa] + [r for r, _ in sb if r not in da]
        for r in regs:
            if da.get(r) == db.get(r):
                continue
            out.append(Change("transitions", f"{u.id}.set.{r}",
                              "added" if r not in da else "removed" if r not in db
                              else "edited",
                              None if r not in da else f"{r} := {da[r]}",
                              None if r not in db else f"{r} := {db[r]}",
                              loc_of(la.get(r, t.loc)), loc_of(lb.get(r, u.loc))))
        if [r for r, _ in sa if r in db] != [r for r, _ in sb if r in da]:
            out.append(Change("transitions", f"{u.id}.set", "moved",
                              ", ".join(r for r, _ in sa), ", ".join(r for r, _ in sb),
                              loc_of(t.loc), loc_of(u.loc)))
    return out


def property_changes(o: Side, n: Side) -> list[Change]:
    """Invariants, acceptance criteria and the maneuver roles that differ."""
    old, new = o.table, n.table
    out: list[Change] = []

    def inv_text(i: Any) -> str:
        where = f" in {', '.join(i.states)}" if i.states else ""
        return f"always {canon(i.expr)}{where}"

    for section, a_items, b_items, text in (
            ("invariants", old.invariants, new.invariants, inv_text),
            ("acceptance", old.acceptance, new.acceptance,
             lambda c: f"require {canon(c.expr)}")):
        a = {x.id: x for x in a_items}
        b = {x.id: x for x in b_items}
        for k in list(a) + [x for x in b if x not in a]:
            ta = text(a[k]) if k in a else None
            tb = text(b[k]) if k in b else None
            if ta != tb:
                out.append(Change(section, k, "added" if ta is None else "removed"
                                  if tb is None else "changed", ta, tb,
                                  loc_of(a[k].loc) if k in a else None,
                                  loc_of(b[k].loc) if k in b else None))
    ma, mb = old.maneuver, new.maneuver

    def man(m: Any) -> str | None:
        if m is None:
            return None
        return (f"start {m.start}, arcs {', '.join(m.arcs)}, gap {m.gap}, lateral {m.lateral}, "
                f"length {m.planned}")

    if man(ma) != man(mb):
        out.append(Change("maneuver", "maneuver", "changed" if ma and mb else
                          "added" if mb else "removed", man(ma), man(mb),
                          loc_of(ma.loc) if ma else None, loc_of(mb.loc) if mb else None))
    return out
