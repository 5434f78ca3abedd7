"""What every report format shares: the verdict counts, titles and locations."""

from __future__ import annotations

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
    "liveness": "Liveness (states that can wait forever)",
}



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
        "notes": sum(r.verdict is Verdict.VIOLATED and r.severity == "info" for r in rs),
        "inconclusive": sum(r.verdict is Verdict.UNKNOWN and r.severity == "error" for r in rs),
    }



def where(r: Result) -> str:
    if r.location is None:
        return ""
    return f"{r.location.file}:{r.location.line}:{r.location.column}"


def group(kind: str) -> str:
    return kind.split(".", 1)[0]

