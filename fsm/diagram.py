"""Diagrams of a table's machine: Mermaid ``stateDiagram-v2`` and Graphviz DOT."""

from __future__ import annotations

from baliza.rules.model import Table


def _label(t_id: str, guard: str, index: int) -> str:
    return f"{index + 1}. {t_id}: {guard}"


def to_mermaid(table: Table) -> str:
    """The machine as Mermaid; edge labels are ``priority. id: guard``.

    >>> from baliza.rules import load
    >>> print(to_mermaid(load("paper")).splitlines()[2])
        [*] --> SEARCH
    """
    lines = ["stateDiagram-v2", f"    %% {table.id}", f"    [*] --> {table.initial.name}"]
    for tr in table.transitions:
        prio = table.outgoing(tr.source).index(tr)
        guard = str(tr.guard).replace(":", "#58;")
        lines.append(f"    {tr.source} --> {tr.target}: {_label(tr.id, guard, prio)}")
    for s in table.states:
        if s.final:
            lines.append(f"    {s.name} --> [*]")
    for s in table.states:
        out = f"speed = {s.outputs['speed']}, steer = {s.outputs['steer']}"
        lines.append(f"    note right of {s.name}: {out.replace(':', '#58;')}")
    return "\n".join(lines)


def _dot_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def to_dot(table: Table) -> str:
    """The machine as Graphviz DOT; edge labels are ``priority. id: guard``."""
    lines = [f'digraph "{_dot_escape(table.id)}" {{', "  rankdir=LR;",
             '  node [shape=box, style=rounded, fontname="Helvetica"];',
             '  edge [fontname="Helvetica", fontsize=10];',
             '  __start [shape=point];', f'  __start -> "{table.initial.name}";']
    for s in table.states:
        shape = ", peripheries=2" if s.final else ""
        label = f"{s.name}\\nspeed = {s.outputs['speed']}\\nsteer = {s.outputs['steer']}"
        text = _dot_escape(label).replace("\\\\n", "\\n")
        lines.append(f'  "{s.name}" [label="{text}"{shape}];')
    for tr in table.transitions:
        prio = table.outgoing(tr.source).index(tr)
        label = _dot_escape(_label(tr.id, str(tr.guard), prio))
        lines.append(f'  "{tr.source}" -> "{tr.target}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines)
