"""Reports of a :class:`verify.results.Report`: text, JSON, SARIF 2.1.0, JUnit XML.

* :func:`to_text` -- for a terminal: results grouped by kind, a verdict symbol
  (``✓`` proved, ``✗`` violated, ``?`` unknown; ``--ascii``: ``+ x ?``), the
  rule-file location ``file:line:col``, witness traces as tables (step, state,
  inputs, registers, outputs, transition fired) and a summary line.
* :func:`to_json` -- the stable document described by ``verify/report/schema.json``.
* :func:`to_sarif` -- SARIF 2.1.0: one ``result`` per check, ``ruleId`` = kind,
  ``level`` from severity and verdict, the location as a region of the rule file.
* :func:`to_junit` -- one ``testcase`` per result; ``failure`` for a violated
  error, ``error`` for an unknown error, ``skipped`` for other unknowns.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path, PurePath
from typing import Any
from urllib.parse import quote
from xml.etree import ElementTree as ET

from baliza.verify.results import Report, Result, Verdict

SCHEMA_ID = "baliza-report/1"

KIND_TITLES = {
    "structure": "Structure of the state graph and declarations",
    "reach": "Reachability (bounded model checking, induction)",
    "invariant": "Invariants (k-induction, bounded model checking)",
    "register": "Register ranges",
    "guard": "Guards (per state, with priority)",
    "partial": "Partial operations on reachable ticks",
    "output": "Declared output ranges on reachable ticks",
    "geometry": "Geometry (Eq. 1, Eq. 5)",
    "closed-loop": "Closed-loop search (a search, not a proof)",
}

_SYMBOLS = {Verdict.PROVED: "✓", Verdict.VIOLATED: "✗", Verdict.UNKNOWN: "?"}
_ASCII = {Verdict.PROVED: "+", Verdict.VIOLATED: "x", Verdict.UNKNOWN: "?"}


def summary(report: Report) -> dict[str, int]:
    """Counts of verdicts (and of violated / unknown errors)."""
    rs = report.results
    return {
        "results": len(rs),
        "proved": sum(r.verdict is Verdict.PROVED for r in rs),
        "violated": sum(r.verdict is Verdict.VIOLATED for r in rs),
        "unknown": sum(r.verdict is Verdict.UNKNOWN for r in rs),
        "errors": sum(r.verdict is Verdict.VIOLATED and r.severity == "error" for r in rs),
        "warnings": sum(r.verdict is Verdict.VIOLATED and r.severity == "warning" for r in rs),
        "inconclusive": sum(r.verdict is Verdict.UNKNOWN and r.severity == "error" for r in rs),
    }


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


def _where(r: Result) -> str:
    if r.location is None:
        return ""
    return f"{r.location.file}:{r.location.line}:{r.location.column}"


def _group(kind: str) -> str:
    return kind.split(".", 1)[0]


def to_text(report: Report, *, verbose: bool = False, ascii_only: bool = False) -> str:
    """The report for a terminal (see the module docstring)."""
    sym = _ASCII if ascii_only else _SYMBOLS
    out = [f"baliza: table {report.table} ({report.file})", ""]
    groups: dict[str, list[Result]] = {}
    for r in report.results:
        groups.setdefault(_group(r.kind), []).append(r)
    for g, rs in groups.items():
        title = KIND_TITLES.get(g, g)
        out.append(f"== {title} ==")
        for r in rs:
            quiet = r.verdict is Verdict.PROVED and not verbose
            if quiet and r.severity != "error" and g in ("structure",):
                continue
            sev = "" if r.verdict is Verdict.PROVED else f" [{r.severity}]"
            out.append(f" {sym[r.verdict]} {r.verdict.value:8s} {r.id}{sev}")
            where = _where(r)
            out.append(f"     {where + ': ' if where else ''}{r.message}")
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


def _clean(v: Any) -> Any:
    """JSON-safe values: NaN becomes null."""
    if isinstance(v, float):
        return None if not math.isfinite(v) else v
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def to_json_data(report: Report) -> dict[str, Any]:
    """The report as the JSON document of ``verify/report/schema.json``."""
    results = []
    for r in report.results:
        results.append({
            "id": r.id,
            "kind": r.kind,
            "verdict": r.verdict.value,
            "severity": r.severity,
            "location": None if r.location is None else {
                "file": r.location.file, "line": r.location.line, "column": r.location.column},
            "message": r.message,
            "witness": _clean(r.witness) if r.witness is not None else None,
            "seconds": round(float(r.seconds), 6),
            "details": _clean(dict(r.details)),
        })
    return {
        "schema": SCHEMA_ID,
        "table": report.table,
        "file": report.file,
        "verdict": report.verdict.value,
        "exit_code": report.exit_code,
        "seconds": round(float(report.seconds), 6),
        "summary": summary(report),
        "results": results,
    }


def to_json(report: Report) -> str:
    return json.dumps(to_json_data(report), indent=2, allow_nan=False)


def _level(r: Result) -> str:
    if r.verdict is Verdict.PROVED:
        return "none"
    if r.verdict is Verdict.VIOLATED:
        return {"error": "error", "warning": "warning"}.get(r.severity, "note")
    return "warning" if r.severity == "error" else "note"


#: The ``uriBaseId`` of relative artifact locations: the directory relative file
#: names are relative to (the working directory of the run; the repository root
#: for ``baliza check paper`` run there, giving ``rules/tables/paper.yaml``).
SRCROOT = "%SRCROOT%"


def _artifact(file: str) -> dict[str, Any]:
    """SARIF ``artifactLocation`` of a location's file name.

    A relative name becomes a relative URI reference (forward slashes, percent-
    encoded) against :data:`SRCROOT`; an absolute path becomes a ``file:`` URI; a
    pseudo name such as ``<string>`` is kept, percent-encoded, as a relative
    reference."""
    path = PurePath(file)
    if path.is_absolute():
        try:
            return {"uri": Path(file).as_uri()}
        except ValueError:
            pass
    rel = "/".join(quote(part, safe="") for part in path.parts) or quote(file, safe="")
    return {"uri": rel, "uriBaseId": SRCROOT}


def to_sarif_data(report: Report, root: str | None = None) -> dict[str, Any]:
    """SARIF 2.1.0 log of the report.

    Relative file names are relative URIs with ``uriBaseId`` ``%SRCROOT%``;
    ``run.originalUriBaseIds`` maps it to ``root`` (default: the working
    directory, which is what :func:`rules.load` made the names relative to)."""
    kinds = sorted({r.kind for r in report.results})
    rules = [{"id": k, "name": k.replace(".", "_"),
              "shortDescription": {"text": KIND_TITLES.get(_group(k), k)}} for k in kinds]
    results = []
    for r in report.results:
        res: dict[str, Any] = {
            "ruleId": r.kind,
            "ruleIndex": kinds.index(r.kind),
            "kind": {"proved": "pass", "violated": "fail", "unknown": "open"}[r.verdict.value],
            "level": _level(r),
            "message": {"text": f"{r.verdict.value}: {r.message}"},
            "partialFingerprints": {"balizaId": r.id},
            "properties": {"id": r.id, "verdict": r.verdict.value, "severity": r.severity},
        }
        if r.location is not None:
            res["locations"] = [{"physicalLocation": {
                "artifactLocation": _artifact(r.location.file),
                "region": {"startLine": max(1, r.location.line),
                           "startColumn": max(1, r.location.column)}}}]
        results.append(res)
    return {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {"name": "baliza", "informationUri":
                                "https://example.invalid/baliza", "rules": rules}},
            "originalUriBaseIds": {SRCROOT: {
                "uri": Path(root or os.getcwd()).resolve().as_uri().rstrip("/") + "/",
                "description": {"text": "the directory relative rule-file names are "
                                "relative to (where baliza ran)"}}},
            "results": results,
        }],
    }


def to_sarif(report: Report) -> str:
    return json.dumps(to_sarif_data(report), indent=2, allow_nan=False)


def to_junit(report: Report) -> str:
    """JUnit XML: a test case per result (see the module docstring)."""
    s = summary(report)
    failures = s["errors"]
    errors = s["inconclusive"]
    skipped = sum(r.verdict is Verdict.UNKNOWN and r.severity != "error" for r in report.results)
    suites = ET.Element("testsuites", name="baliza", tests=str(len(report.results)),
                        failures=str(failures), errors=str(errors),
                        time=f"{report.seconds:.3f}")
    suite = ET.SubElement(suites, "testsuite", name=f"baliza.{report.table}",
                          tests=str(len(report.results)), failures=str(failures),
                          errors=str(errors), skipped=str(skipped),
                          time=f"{report.seconds:.3f}")
    for r in report.results:
        case = ET.SubElement(suite, "testcase", classname=r.kind, name=r.id,
                             time=f"{r.seconds:.3f}")
        where = _where(r)
        text = f"{where}: {r.message}" if where else r.message
        if r.witness and r.witness.get("trace"):
            text += "\n" + "\n".join(trace_table(r.witness["trace"], ascii_only=True))
        if r.verdict is Verdict.VIOLATED and r.severity == "error":
            ET.SubElement(case, "failure", message=r.message, type=r.kind).text = text
        elif r.verdict is Verdict.UNKNOWN and r.severity == "error":
            ET.SubElement(case, "error", message=r.message, type="unknown").text = text
        elif r.verdict is Verdict.UNKNOWN:
            ET.SubElement(case, "skipped", message=r.message)
        elif r.verdict is Verdict.VIOLATED:
            ET.SubElement(case, "system-out").text = f"{r.severity}: {text}"
    return ET.tostring(suites, encoding="unicode", xml_declaration=True) + "\n"


FORMATS = {"text": to_text, "json": to_json, "sarif": to_sarif, "junit": to_junit}


def render(report: Report, fmt: str, **kw: Any) -> str:
    if fmt == "text":
        return to_text(report, **kw)
    return str(FORMATS[fmt](report))
