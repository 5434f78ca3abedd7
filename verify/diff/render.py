"""``baliza diff`` reports: text for a terminal, JSON (``schema.json`` beside this
module) and SARIF 2.1.0 (results at NEW's lines, OLD's lines as ``relatedLocations``)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from baliza.verify.diff.behaviour import describe
from baliza.verify.diff.model import (
    REACHABLE,
    UNREACHABLE,
    Change,
    Difference,
    DiffReport,
    SideInfo,
)
from baliza.verify.report.sarif import SRCROOT, _artifact
from baliza.verify.results import Location, Verdict

SCHEMA_ID = "baliza-diff/1"


def schema() -> dict[str, Any]:
    """The JSON Schema of :func:`to_json_data` (package data ``schema.json``)."""
    text = resources.files("baliza.verify.diff").joinpath("schema.json").read_text("utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def _clean(v: Any) -> Any:
    """JSON-safe values: NaN and infinities become null."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _loc(loc: Location | None) -> dict[str, Any] | None:
    if loc is None:
        return None
    return {"file": loc.file, "line": loc.line, "column": loc.column}


def _side(s: SideInfo) -> dict[str, Any]:
    return {"spec": s.spec, "file": s.file, "table": s.table, "revision": s.revision}


def to_json_data(r: DiffReport) -> dict[str, Any]:
    """The report as the JSON document of ``schema.json``."""
    cl = r.closed_loop
    return {
        "schema": SCHEMA_ID,
        "old": _side(r.old),
        "new": _side(r.new),
        "verdict": r.verdict,
        "exit_code": r.exit_code,
        "seconds": round(r.seconds, 6),
        "changes": [{"section": c.section, "name": c.name, "what": c.what, "old": c.old,
                     "new": c.new, "old_location": _loc(c.old_loc),
                     "new_location": _loc(c.new_loc), "message": c.message}
                    for c in r.changes],
        "states": [{"state": s.state, "new_state": s.new_state, "kind": s.kind,
                    "item": s.item, "verdict": s.verdict.value, "message": s.message,
                    "unreachable_proved": s.reach_proved, "seconds": round(s.seconds, 6)}
                   for s in r.states],
        "differences": [{"id": d.id, "state": d.state, "new_state": d.new_state,
                         "kind": d.kind, "item": d.item, "verdict": d.verdict.value,
                         "message": d.message, "old_transition": d.old_transition,
                         "new_transition": d.new_transition,
                         "old_location": _loc(d.old_loc), "new_location": _loc(d.new_loc),
                         "witness": _clean(d.witness), "reach": d.reach,
                         "reach_message": d.reach_message,
                         "trace": _clean(list(d.trace)) if d.trace is not None else None}
                        for d in r.differences],
        "equivalence": {"verdict": r.equivalence.verdict.value,
                        "message": r.equivalence.message, "depth": r.equivalence.depth},
        "verdicts": None if r.verdicts is None else [
            {"id": v.id, "kind": v.kind, "severity": v.severity, "old": v.old, "new": v.new,
             "old_location": _loc(v.old_loc), "new_location": _loc(v.new_loc),
             "message": v.message} for v in r.verdicts],
        "closed_loop": None if cl is None else {
            "d_mm": list(cl.d_values), "p_mm": list(cl.p_values),
            "old_classes": [list(x) for x in cl.old_classes],
            "new_classes": [list(x) for x in cl.new_classes],
            "old_counts": dict(cl.old_counts), "new_counts": dict(cl.new_counts),
            "cells": cl.cells, "changed": cl.changed, "seconds": round(cl.seconds, 6),
            "plot": cl.plot,
            "changes": [{"old": c.old, "new": c.new, "cells": len(c.cells),
                         "d_p_mm": [list(x) for x in c.cells],
                         "representative": list(c.representative),
                         "old_command": c.old_command, "new_command": c.new_command}
                        for c in cl.changes]},
    }


def to_json(r: DiffReport) -> str:
    return json.dumps(to_json_data(r), indent=2, allow_nan=False) + "\n"


# ------------------------------------------------------------------ SARIF
def _phys(loc: Location, side: SideInfo, path: str | None) -> dict[str, Any]:
    file = loc.file
    props: dict[str, Any] = {}
    if side.revision is not None and path is not None and file == side.file:
        file = path
        props["revision"] = side.revision
    out: dict[str, Any] = {"physicalLocation": {
        "artifactLocation": _artifact(file),
        "region": {"startLine": max(1, loc.line), "startColumn": max(1, loc.column)}}}
    if props:
        out["properties"] = props
    return out


def to_sarif_data(r: DiffReport, old_path: str | None = None, root: str | None = None
                  ) -> dict[str, Any]:
    """SARIF 2.1.0: one result per change, behaviour difference and changed verdict,
    at NEW's line; OLD's line as a related location (``old_path``: OLD's file in the
    working tree, for a revision)."""
    rows: list[tuple[str, str, str, Location | None, Location | None, str]] = []
    for c in r.changes:
        rows.append((f"diff.{c.section}", f"{c.section}.{c.name}", "note", c.old_loc,
                     c.new_loc, c.message))
    for d in r.differences:
        level = "error" if d.reach == REACHABLE else "warning" if d.verdict is \
            Verdict.VIOLATED and d.reach != UNREACHABLE else "note"
        rows.append((f"diff.behaviour.{d.kind}", d.id, level, d.old_loc, d.new_loc,
                     f"{d.message} [{d.reach}: {d.reach_message}]"))
    for v in r.verdicts or []:
        rows.append((f"diff.verdict.{v.kind}", v.id,
                     "warning" if v.new == "violated" else "note", v.old_loc, v.new_loc,
                     f"check {v.id}: {v.old or 'absent'} -> {v.new or 'absent'}: {v.message}"))
    kinds = sorted({k for k, *_ in rows})
    results = []
    for kind, rid, level, old, new, msg in rows:
        res: dict[str, Any] = {"ruleId": kind, "ruleIndex": kinds.index(kind), "level": level,
                               "message": {"text": msg},
                               "partialFingerprints": {"balizaDiffId": rid}}
        where = new or old
        if where is not None:
            side = r.new if new is not None else r.old
            res["locations"] = [_phys(where, side, None if new is not None else old_path)]
        if old is not None and new is not None:
            rel = _phys(old, r.old, old_path)
            rel["id"] = 1
            rel["message"] = {"text": f"in OLD ({r.old.spec})"}
            res["relatedLocations"] = [rel]
        results.append(res)
    return {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {"name": "baliza diff", "informationUri":
                                "https://example.invalid/baliza",
                                "rules": [{"id": k, "name": k.replace(".", "_")}
                                          for k in kinds]}},
            "originalUriBaseIds": {SRCROOT: {
                "uri": Path(root or os.getcwd()).resolve().as_uri().rstrip("/") + "/"}},
            "results": results,
            "properties": {"verdict": r.verdict, "exit_code": r.exit_code},
        }],
    }


def to_sarif(r: DiffReport, old_path: str | None = None) -> str:
    return json.dumps(to_sarif_data(r, old_path), indent=2, allow_nan=False) + "\n"


# ------------------------------------------------------------------ text
def _where(loc: Location | None) -> str:
    return "-" if loc is None else f"{loc.file}:{loc.line}:{loc.column}"


def _v(x: Any) -> str:
    if x is None:
        return "none"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def _witness_lines(d: Difference, indent: str) -> list[str]:
    w = d.witness
    if not w:
        return []
    ins = ", ".join(f"{k}={_v(v) if v is not None else 'no reading'}"
                    for k, v in w["inputs"].items())
    regs_o, regs_n = w["registers"]["old"], w["registers"]["new"]
    shared = [k for k in regs_o if k in regs_n]
    regs = ", ".join(f"{k}={_v(regs_o[k])}" for k in shared)
    only = [f"{k}={_v(v)} (OLD)" for k, v in regs_o.items() if k not in regs_n] + \
        [f"{k}={_v(v)} (NEW)" for k, v in regs_n.items() if k not in regs_o]
    out = [f"{indent}witness: in {w['state']}, inputs {ins}",
           f"{indent}         registers {', '.join([regs] + only if regs else only)}"]
    return out


def _trace_lines(rows: Sequence[Mapping[str, Any]], indent: str) -> list[str]:
    out = []
    for row in rows:
        a, b = row["old"], row["new"]

        def does(x: Mapping[str, Any]) -> str:
            if x.get("error"):
                return "fails"
            return f"{x['transition'] or 'stay'} -> {x['state']}"

        out.append(f"{indent}tick {row['step']}: OLD {does(a)}; NEW {does(b)}")
    return out


def to_text(r: DiffReport, verbose: bool = False, ascii_only: bool = False) -> str:
    """The report for a terminal: every change and difference with its lines, the
    first witness of each state and kind (``verbose``: all, with traces)."""
    ok, bad, unk, arrow = ("=", "x", "?", "->") if ascii_only else ("✓", "✗", "?", "→")
    lines = [f"baliza diff {r.old.spec} {arrow} {r.new.spec} "
             f"(tables {r.old.table} {arrow} {r.new.table})", ""]
    lines.append(f"Declarations and structure: {len(r.changes)} change(s)")
    for c in r.changes:
        lines.append(f"  {_change_line(c, arrow)}")
        lines.append(f"      NEW {_where(c.new_loc)}   OLD {_where(c.old_loc)}")
    lines.append("")
    n_diff = sum(d.verdict is Verdict.VIOLATED for d in r.differences)
    lines.append(f"Behaviour by state (z3; each difference replayed by both reference "
                 f"engines): {n_diff} difference(s)")
    by_state: dict[str, list[Any]] = {}
    for s in r.states:
        by_state.setdefault(s.state, []).append(s)
    for state, rows in by_state.items():
        new_state = rows[0].new_state
        name = state if state == new_state else f"{state} {arrow} {new_state}"
        same = [x for x in rows if x.verdict is Verdict.PROVED]
        diff = [x for x in rows if x.verdict is not Verdict.PROVED]
        if not diff:
            lines.append(f"  {ok} {name}: the same behaviour for every input and register "
                         "value in the declared domains (proved)")
            continue
        labels = ", ".join(f"{x.kind}{' ' + x.item if x.item else ''}"
                           f"{'' if x.verdict is Verdict.VIOLATED else ' (undecided)'}"
                           for x in diff)
        lines.append(f"  {bad} {name}: differs in {labels}; the same in {len(same)} other "
                     "kind(s) (proved)")
        mine = [d for d in r.differences if d.state == state]
        # the first difference of each kind (a reachable one if there is), unless verbose
        firsts: dict[tuple[str, str], Difference] = {}
        for d in mine:
            k = (d.kind, d.item)
            if k not in firsts or (d.reach == REACHABLE and firsts[k].reach != REACHABLE):
                firsts[k] = d
        for d in mine if verbose else list(firsts.values()):
            mark = bad if d.verdict is Verdict.VIOLATED else unk
            more = sum((x.kind, x.item) == (d.kind, d.item) for x in mine) - 1
            extra = f" (+{more} more, -v lists them)" if more and not verbose else ""
            lines.append(f"      {mark} {d.message.split(': ', 1)[-1]}{extra}")
            lines.append(f"          NEW {_where(d.new_loc)}   OLD {_where(d.old_loc)}"
                         f"   [{_reach_tag(d)}]")
            if verbose:
                lines.append(f"          {d.reach_message}")
            lines += _witness_lines(d, "          ")
            if verbose and d.trace:
                lines += _trace_lines(d.trace, "            ")
    lines.append("")
    eq = r.equivalence
    word = {Verdict.PROVED: "the same", Verdict.VIOLATED: "DIFFERENT",
            Verdict.UNKNOWN: "undecided"}[eq.verdict]
    lines.append(f"Reachable behaviour (lockstep from the initial states, depth {eq.depth}): "
                 f"{word}: {eq.message}")
    first = [d for d in r.differences if d.reach == REACHABLE and d.trace]
    if first:
        d = min(first, key=lambda x: len(x.trace or ()))
        last = (d.trace or [{}])[-1]
        where = last["old"]["source"] if last["old"]["source"] == last["new"]["source"] else \
            f"{last['old']['source']} (OLD) / {last['new']['source']} (NEW)"
        lines.append(f"  first divergence, in {where}: "
                     f"{describe(d.kind, d.item, last['old'], last['new'])}")
        lines += _trace_lines(d.trace or (), "    ")
    lines.append("")
    if r.verdicts is not None:
        lines.append(f"Verdicts of baliza check: {len(r.verdicts)} changed")
        for v in r.verdicts:
            at = f"NEW {_where(v.new_loc)}" if v.new_loc else f"OLD {_where(v.old_loc)}"
            lines.append(f"  {v.id}: {v.old or 'absent'} {arrow} {v.new or 'absent'} "
                         f"({v.severity}; {at})")
        lines.append("")
    cl = r.closed_loop
    if cl is not None:
        lines.append(f"Closed loop ({len(cl.d_values)} d x {len(cl.p_values)} p = {cl.cells} "
                     f"cells, noise-free, batch kernel, {cl.seconds:.1f} s): "
                     f"{cl.changed} changed")
        lines.append("  OLD: " + ", ".join(f"{k} {v}" for k, v in cl.old_counts.items()))
        lines.append("  NEW: " + ", ".join(f"{k} {v}" for k, v in cl.new_counts.items()))
        for cc in cl.changes:
            d_mm, p_mm = cc.representative
            lines.append(f"  {cc.old} {arrow} {cc.new}: {len(cc.cells)} cell(s); e.g. "
                         f"d = {d_mm:.1f} mm, p = {p_mm:.1f} mm:")
            lines.append(f"      {cc.old_command}")
            lines.append(f"      {cc.new_command}")
        if cl.plot:
            lines.append(f"  difference map: {cl.plot}")
        lines.append("")
    lines.append(f"-- verdict: {r.verdict.upper()} (exit {r.exit_code}) in {r.seconds:.1f} s")
    return "\n".join(lines) + "\n"


def _reach_tag(d: Difference) -> str:
    if d.reach == REACHABLE:
        return f"reachable: after {len(d.trace or ())} tick(s) in lockstep"
    if d.reach == UNREACHABLE:
        return "unreachable (proved)"
    if "first differ earlier" in d.reach_message:
        return "behind an earlier divergence"
    return "reachability undecided"


def _change_line(c: Change, arrow: str) -> str:
    if c.what == "added":
        return f"+ {c.section} {c.name}: {c.new}"
    if c.what == "removed":
        return f"- {c.section} {c.name}: {c.old}"
    return f"~ {c.section} {c.name} {c.what}: {c.old} {arrow} {c.new}"


def render(r: DiffReport, fmt: str, *, verbose: bool = False, ascii_only: bool = False,
           old_path: str | None = None) -> str:
    """The report in ``fmt``: ``text``, ``json`` or ``sarif``."""
    if fmt == "json":
        return to_json(r)
    if fmt == "sarif":
        return to_sarif(r, old_path)
    return to_text(r, verbose=verbose, ascii_only=ascii_only)
