"""The report for a terminal: results grouped by kind, verdict symbols, witness tables.

``✓`` proved, ``✗`` violated, ``?`` unknown (``--ascii``: ``+ x ?``); the rule-file
location ``file:line:col``; witness traces as tables (step, state, inputs,
registers, outputs, transition fired); a summary line.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from baliza.verify.report.common import KIND_TITLES, group, summary, where
from baliza.verify.results import Report, Result, Verdict

_ASCII = {Verdict.PROVED: "+", Verdict.VIOLATED: "x", Verdict.UNKNOWN: "?"}


_SYMBOLS = {Verdict.PROVED: "✓", Verdict.VIOLATED: "✗", Verdict.UNKNOWN: "?"}
_ASCII = {Verdict.PROVED: "+", Verdict.VIOLATED: "x", Verdict.UNKNOWN: "?"}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        return f"{v:.6g}"
    return str(v)


def _kv(values: Mapping[str, Any] | None, ascii_only: bool = False) -> str:
    if not values:
        return ""
    text = " ".join(f"{k}={_fmt(v)}" for k, v in values.items())
    return text.replace("—", "nan") if ascii_only else text


def trace_table(rows: Sequence[Mapping[str, Any]], ascii_only: bool = False) -> list[str]:
    """A witness trace as aligned text lines."""
    head = ["step", "state", "transition", "inputs", "registers", "outputs"]
    body = []
    for r in rows:
        arrow = "->" if ascii_only else "→"
        st = r.get("state", "")
        src = r.get("source", st)
        state = st if src == st else f"{src}{arrow}{st}"
        tr = r.get("transition") or ("(error)" if r.get("error") else "(stay)")
        body.append([str(r.get("step", "")), state, tr, _kv(r.get("inputs"), ascii_only),
                     _kv(r.get("registers"), ascii_only), _kv(r.get("outputs"), ascii_only)])
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h)
              for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)).rstrip()]
    for b in body:
        lines.append("  ".join(c.ljust(w) for c, w in zip(b, widths, strict=True)).rstrip())
    for r in rows:
        if r.get("error"):
            lines.append(f"engine: {r['error']}")
    return lines



def to_text(report: Report, *, verbose: bool = False, ascii_only: bool = False) -> str:
    """The report for a terminal (see the module docstring)."""
    sym = _ASCII if ascii_only else _SYMBOLS
    out = [f"baliza: table {report.table} ({report.file})", ""]
    groups: dict[str, list[Result]] = {}
    for r in report.results:
        groups.setdefault(group(r.kind), []).append(r)
    for g, rs in groups.items():
        title = KIND_TITLES.get(g, g)
        out.append(f"== {title} ==")
        for r in rs:
            quiet = r.verdict is Verdict.PROVED and not verbose
            if quiet and r.severity != "error" and g in ("structure",):
                continue
            sev = "" if r.verdict is Verdict.PROVED else f" [{r.severity}]"
            out.append(f" {sym[r.verdict]} {r.verdict.value:8s} {r.id}{sev}")
            loc = where(r)
            out.append(f"     {loc + ': ' if loc else ''}{r.message}")
            show = r.witness and (r.verdict is not Verdict.PROVED or verbose)
            if show and r.witness:
                w = r.witness
                if w.get("trace"):
                    out.extend("       " + line for line in trace_table(w["trace"], ascii_only))
                if w.get("values") is not None:
                    out.append(f"       values: {_kv(w['values'], ascii_only)}")
                for f in w.get("rules_fired") or ():
                    out.append(f"       {f['t']:8.2f} s  {f['rule']:<16} {f['from']} "
                               f"{'->' if ascii_only else '→'} {f['to']}")
                if w.get("replay"):
                    out.append(f"       replay: {w['replay']}")
                if w.get("state") is not None and w.get("inputs") is not None:
                    out.append(f"       at: state {w['state']}; registers "
                               f"{_kv(w.get('registers'), ascii_only)}; inputs "
                               f"{_kv(w.get('inputs'), ascii_only)}")
        out.append("")
    s = summary(report)
    out.append(f"{s['results']} results: {s['proved']} proved, {s['violated']} violated "
               f"({s['errors']} errors, {s['warnings']} warnings), {s['unknown']} unknown "
               f"({s['inconclusive']} inconclusive errors) in {report.seconds:.2f} s "
               f"-- verdict: {report.verdict.value.upper()}")
    return "\n".join(out) + "\n"
