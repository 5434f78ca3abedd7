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
#: an info result that found its fact (an implicit stay the table intends, a note):
#: reported, never a failure, so it does not wear the mark of a violation
_NOTE, _NOTE_ASCII = "•", "i"


def _mark(r: Result, ascii_only: bool) -> tuple[str, str]:
    """The symbol and the word of a result's line."""
    if r.verdict is Verdict.VIOLATED and r.severity == "info":
        return (_NOTE_ASCII if ascii_only else _NOTE), "note"
    return (_ASCII if ascii_only else _SYMBOLS)[r.verdict], r.verdict.value


def fmt_value(v: Any) -> str:
    """A witness value: short when that is exact, else every digit it needs.

    A value is printed with 6 significant digits only when those read back as the
    same float; otherwise in full (the shortest repr that round-trips), so that
    ``SF1 = 299.0000000001`` never shows as ``299`` beside a guard ``SF1 > 299``.
    """
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        short = f"{v:.6g}"
        return short if float(short) == v else repr(v)
    return str(v)


def _kv(values: Mapping[str, Any] | None, ascii_only: bool = False) -> str:
    if not values:
        return ""
    text = " ".join(f"{k}={fmt_value(v)}" for k, v in values.items())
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
    out = [f"baliza: table {report.table} ({report.file})", ""]
    hidden = 0
    groups: dict[str, list[Result]] = {}
    for r in report.results:
        groups.setdefault(group(r.kind), []).append(r)
    for g, rs in groups.items():
        title = KIND_TITLES.get(g, g)
        out.append(f"== {title} ==")
        hidden_here = 0
        for r in rs:
            quiet = r.verdict is Verdict.PROVED and not verbose
            if quiet and r.severity != "error" and g in ("structure",):
                hidden_here += 1
                continue
            mark, word = _mark(r, ascii_only)
            sev = "" if r.verdict is Verdict.PROVED or word == "note" else f" [{r.severity}]"
            out.append(f" {mark} {word:8s} {r.id}{sev}")
            loc = where(r)
            out.append(f"     {loc + ': ' if loc else ''}{r.message}")
            if r.cause is not None:
                out.append(f"       follows from: {r.cause}")
            if r.related and r.verdict is not Verdict.PROVED:
                for x in r.related:
                    out.append(f"       {'at' if x.step else 'see'} "
                               f"{x.location.file}:{x.location.line}:{x.location.column}: "
                               f"{x.message}")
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
        if hidden_here:
            out.append(f"   ({hidden_here} more proved, not shown; -v shows every result)")
            hidden += hidden_here
        out.append("")
    out.append(summary_line(report))
    return "\n".join(out) + "\n"


def summary_line(report: Report) -> str:
    """Counts of every verdict and severity, the verdict and the exit code, in one line.

    The verdict and the exit code are :attr:`Report.verdict` and
    :attr:`Report.exit_code`: only results of severity ``error`` decide them
    (``warning`` too with ``--strict``); the others are counted here so that
    nothing is left out.
    """
    s = summary(report)
    line = (f"{s['results']} results: {s['proved']} proved, {s['violated']} violated "
            f"({s['errors']} errors, {s['warnings']} warnings, {s['notes']} notes), "
            f"{s['unknown']} unknown ({s['inconclusive']} errors, "
            f"{s['unknown'] - s['inconclusive']} warnings or notes) in {report.seconds:.2f} s "
            f"-- verdict: {report.verdict.value.upper()} (exit {report.exit_code})")
    reported = sum(r.verdict is not Verdict.PROVED and not report.counts(r)
                   for r in report.results)
    if report.verdict is Verdict.PROVED and reported:
        line += (f"; {reported} {'result is' if reported == 1 else 'results are'} reported "
                 "without failing the run" + ("" if report.strict else
                                              " (--strict makes warnings fail it)"))
    return line
