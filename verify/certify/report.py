"""Readable summary and SARIF of a certificate (:class:`verify.certify.cells.CertifyResult`)."""

from __future__ import annotations

import math
from typing import Any

from baliza.rules.model import Table
from baliza.verify.certify.cells import VERDICTS, CertifyResult, CertifySpec


def edges(result: CertifyResult) -> dict[str, Any]:
    """The certified edges over d: per d strip (the first cells' d bounds), the smallest p
    from which every cell up to p_max parks (``parks`` or ``parks-short``), and the largest
    p below which every cell refuses [mm]; NaN where there is none."""
    strips: dict[tuple[float, float], list[Any]] = {}
    for c in result.cells:
        d0, d1, _, _ = c.box
        strips.setdefault((d0, d1), []).append(c)
    rows = []
    for (d0, d1), cells in sorted(strips.items()):
        cells.sort(key=lambda c: c.box[2])
        park_from = math.nan
        for c in reversed(cells):
            if c.verdict in ("parks", "parks-short"):
                park_from = c.box[2]
            else:
                break
        refuse_to = math.nan
        for c in cells:
            if c.verdict == "refuses":
                refuse_to = c.box[3]
            else:
                break
        rows.append({"d_mm": [d0, d1], "parks_from_p_mm": park_from,
                     "refuses_below_p_mm": refuse_to})
    return {"strips": rows}


def uncertainty_text(s: CertifySpec) -> str:
    """The start ranges and error bounds besides d and p, in words."""
    parts = []
    if s.lateral != (0.0, 0.0):
        parts.append(f"lateral {s.lateral[0]:g}..{s.lateral[1]:g} mm")
    if s.heading != (0.0, 0.0):
        parts.append(f"heading {math.degrees(s.heading[0]):g}..{math.degrees(s.heading[1]):g}"
                     " deg")
    if not s.noisy:
        parts.append("noise-free")
    else:
        if s.laser_abs or s.laser_rel:
            parts.append(f"laser error <= max({s.laser_abs:g} mm, {100 * s.laser_rel:g} %)")
        if s.compass:
            parts.append(f"compass error <= {math.degrees(s.compass):g} deg")
        if s.odometer_rel:
            parts.append(f"odometer scale error <= {100 * s.odometer_rel:g} %")
    return ", ".join(parts)


def summary(result: CertifyResult, table: Table) -> str:
    """A few lines: counts and areas per verdict, the decided share, the undecided cells."""
    counts, areas = result.counts(), result.areas()
    total = sum(areas.values())
    s = result.spec
    lines = [f"certify {result.table_id}: d {s.d[0]:g}..{s.d[1]:g} mm, p {s.p[0]:g}..{s.p[1]:g}"
             f" mm, start {s.start[0]:g}..{s.start[1]:g} mm, {len(s.phases)} scan phases, "
             f"{uncertainty_text(s)}; {result.analysed} cells analysed in "
             f"{result.seconds:.1f} s"]
    lines.append("  " + ", ".join(f"{v} {counts[v]} ({100 * areas[v] / total:.1f} %)"
                                  for v in VERDICTS if counts[v]))
    lines.append(f"  decided: {100 * result.decided_fraction():.2f} % of the area")
    for c in result.cells:
        if c.verdict in ("violated", "unknown"):
            d0, d1, p0, p1 = c.box
            line = f"  {c.verdict}: d {d0:g}..{d1:g}, p {p0:g}..{p1:g}: {c.reason}"
            if c.witness:
                line += f"\n    replay: {c.witness['replay']}"
            lines.append(line)
    for note in result.notes:
        lines.append(f"  note: {note}")
    return "\n".join(lines)


def sarif(result: CertifyResult) -> dict[str, Any]:
    """SARIF 2.1.0: one result per violated (error) or unknown (warning) cell."""
    results = []
    for c in result.cells:
        if c.verdict not in ("violated", "unknown"):
            continue
        d0, d1, p0, p1 = c.box
        msg = f"cell d {d0:g}..{d1:g} mm, p {p0:g}..{p1:g} mm: {c.reason}"
        if c.witness:
            msg += f"; replay: {c.witness['replay']}"
        results.append({
            "ruleId": f"certify.{c.verdict}",
            "level": "error" if c.verdict == "violated" else "warning",
            "message": {"text": msg},
            "locations": [{"physicalLocation": {"artifactLocation": {"uri": result.spec.rules}}}],
            "properties": c.to_json(),
        })
    rules = [{"id": "certify.violated", "shortDescription": {
        "text": "a run of the cell touches an obstacle or fails (replayed)"}},
        {"id": "certify.unknown", "shortDescription": {
            "text": "the certificate could not decide the cell"}}]
    return {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [{"tool": {"driver": {"name": "baliza certify", "rules": rules}},
                  "results": results}],
    }
