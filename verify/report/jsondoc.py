"""The stable JSON document of a report, described by ``verify/report/schema.json``."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from baliza.verify.report.common import SCHEMA_ID, summary
from baliza.verify.results import Location, Report


def _clean(v: Any) -> Any:
    """JSON-safe values: NaN becomes null."""
    if isinstance(v, float):
        return None if not math.isfinite(v) else v
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _loc(loc: Location) -> dict[str, Any]:
    return {"file": loc.file, "line": loc.line, "column": loc.column}


def to_json_data(report: Report) -> dict[str, Any]:
    """The report as the JSON document of ``verify/report/schema.json``."""
    results = []
    for r in report.results:
        results.append({
            "id": r.id,
            "kind": r.kind,
            "verdict": r.verdict.value,
            "severity": r.severity,
            "location": None if r.location is None else _loc(r.location),
            "message": r.message,
            "witness": _clean(r.witness) if r.witness is not None else None,
            "seconds": round(float(r.seconds), 6),
            "details": _clean(dict(r.details)),
            "related": [{"location": _loc(x.location), "message": x.message, "step": x.step}
                        for x in r.related],
            "cause": r.cause,
        })
    return {
        "schema": SCHEMA_ID,
        "table": report.table,
        "file": report.file,
        "verdict": report.verdict.value,
        "exit_code": report.exit_code,
        "seconds": round(float(report.seconds), 6),
        "groups": {g: round(float(t), 6) for g, t in report.groups},
        "summary": summary(report),
        "results": results,
    }


def to_json(report: Report) -> str:
    return json.dumps(to_json_data(report), indent=2, allow_nan=False)

