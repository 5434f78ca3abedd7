"""SARIF 2.1.0: one ``result`` per check, ``ruleId`` = kind, ``level`` from severity and
verdict, the location as a region of the rule file (relative URIs with ``%SRCROOT%``);
the related locations (the transitions a witness fires, the criterion an acceptance
failure misses) as ``relatedLocations``, and the fired transitions in order as the
result's ``codeFlows`` thread."""

from __future__ import annotations

import json
import os
from pathlib import Path, PurePath
from typing import Any
from urllib.parse import quote

from baliza.verify.report.common import KIND_TITLES, group
from baliza.verify.results import Location, Report, Result, Verdict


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


def _physical(loc: Location) -> dict[str, Any]:
    return {"artifactLocation": _artifact(loc.file),
            "region": {"startLine": max(1, loc.line), "startColumn": max(1, loc.column)}}


def to_sarif_data(report: Report, root: str | None = None) -> dict[str, Any]:
    """SARIF 2.1.0 log of the report.

    Relative file names are relative URIs with ``uriBaseId`` ``%SRCROOT%``;
    ``run.originalUriBaseIds`` maps it to ``root`` (default: the working
    directory, which is what :func:`rules.load` made the names relative to)."""
    kinds = sorted({r.kind for r in report.results})
    rules = [{"id": k, "name": k.replace(".", "_"),
              "shortDescription": {"text": KIND_TITLES.get(group(k), k)}} for k in kinds]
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
            res["locations"] = [{"physicalLocation": _physical(r.location)}]
        if r.related:
            res["relatedLocations"] = [
                {"id": i, "physicalLocation": _physical(x.location), "message": {"text": x.message}}
                for i, x in enumerate(r.related)]
        steps = [x for x in r.related if x.step]
        if steps:
            res["codeFlows"] = [{
                "message": {"text": "the transitions the witness fires, in order"},
                "threadFlows": [{"locations": [
                    {"location": {"physicalLocation": _physical(x.location),
                                  "message": {"text": x.message}},
                     "executionOrder": n}
                    for n, x in enumerate(steps)]}]}]
        if r.cause is not None:
            res["properties"]["cause"] = r.cause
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


