"""Readable summary and SARIF of a certificate (:class:`verify.certify.cells.CertifyResult`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from baliza.rules.model import Table
from baliza.verify.certify.cells import VERDICTS, CertifyResult, CertifySpec


@dataclass(frozen=True)
class Strip:
    """One strip of d [mm] of a certificate: its certified edges and the exact p*(d).

    ``refuses_to``: every cell of the strip with p up to it refuses (from the domain's
    bottom; NaN: the bottom cell does not). ``parks_from`` .. ``parks_to``: the first run
    of cells above that which all park (``parks`` or ``parks-short``; NaN: none);
    ``parks_to`` is the domain's top unless a cell above the run does not park.
    ``p_star``: the least and greatest p*(d) at the strip's ends and middle (NaN where
    no p in the range is feasible at one of them, or the table has no Eq. 5 geometry).
    """

    d: tuple[float, float]
    refuses_to: float
    parks_from: float
    parks_to: float
    p_star: tuple[float, float]


@dataclass(frozen=True)
class Tightness:
    """Where the certified edge lies against the verifier's p*(d) [mm].

    ``parks_above``: every strip parks from ``p*(d) + parks_above`` (the largest
    ``parks_from - min p*`` over the strips), up to ``parks_to``; ``refuses_below``:
    every strip refuses up to ``p*(d) - refuses_below``; ``band``: the widest gap
    between the two edges of a strip (where a cell is ``safe``, ``unknown`` or
    ``violated``). NaN when some strip has no such edge. ``to_top``: the strips whose
    parking run reaches the domain's top.
    """

    strips: list[Strip]
    parks_above: float
    refuses_below: float
    band: float
    to_top: int


def tightness(result: CertifyResult, table: Table) -> Tightness:
    """The certified edges per strip of d (the finest strips of the cells) against the
    verifier's p*(d) (:func:`verify.geometry.boundary.feasibility_boundary`, evaluated
    at each strip's ends and middle)."""
    from baliza.verify.geometry.boundary import feasibility_boundary
    from baliza.verify.geometry.spec import GeometryUnavailable

    cuts = sorted({v for c in result.cells for v in c.box[:2]})
    pairs = list(zip(cuts[:-1], cuts[1:], strict=True))
    ds = sorted({v for a, b in pairs for v in (a, (a + b) / 2, b)})
    try:
        star = dict(zip(ds, feasibility_boundary(table, ds).p_star.tolist(), strict=True))
    except GeometryUnavailable:
        # no maneuver roles (or no Eq. 5 geometry): the edges without p*
        star = dict.fromkeys(ds, math.nan)
    top = max((c.box[3] for c in result.cells), default=math.nan)
    strips = []
    for a, b in pairs:
        cells = sorted((c for c in result.cells if c.box[0] <= a and c.box[1] >= b),
                       key=lambda c: c.box[2])
        refuse_to = math.nan
        k = 0
        while k < len(cells) and cells[k].verdict == "refuses":
            refuse_to = cells[k].box[3]
            k += 1
        while k < len(cells) and cells[k].verdict not in ("parks", "parks-short"):
            k += 1
        park_from = park_to = math.nan
        while k < len(cells) and cells[k].verdict in ("parks", "parks-short"):
            if math.isnan(park_from):
                park_from = cells[k].box[2]
            park_to = cells[k].box[3]
            k += 1
        ps = [star[v] for v in (a, (a + b) / 2, b)]
        lim = ((math.nan, math.nan) if any(math.isnan(v) for v in ps)
               else (min(ps), max(ps)))
        strips.append(Strip((a, b), refuse_to, park_from, park_to, lim))

    def worst(vals: list[float]) -> float:
        return max(vals) if vals and not any(math.isnan(v) for v in vals) else math.nan

    return Tightness(strips,
                     worst([s.parks_from - s.p_star[0] for s in strips]),
                     worst([s.p_star[1] - s.refuses_to for s in strips]),
                     worst([s.parks_from - s.refuses_to for s in strips]),
                     sum(1 for s in strips if s.parks_to == top))


def tightness_text(t: Tightness) -> str:
    """One line: the certified edges against p*(d)."""
    def mm(v: float) -> str:
        return "none" if math.isnan(v) else f"{v:+.1f} mm"

    n = len(t.strips)

    def some(what: str, have: int) -> str:
        return (f"no strip {what}" if have == 0 else
                f"{what} in {have} of {n} strips only (no edge common to all)")

    n_park = sum(1 for s in t.strips if not math.isnan(s.parks_from))
    n_ref = sum(1 for s in t.strips if not math.isnan(s.refuses_to))
    parts = [f"parks from p*(d) {mm(t.parks_above)}" if n_park == n and n
             else some("parks", n_park),
             f"refuses up to p*(d) {mm(-t.refuses_below)}" if n_ref == n and n
             else some("refuses", n_ref)]
    if not math.isnan(t.band):
        parts.append(f"band at most {mm(t.band).lstrip('+')} wide")
    up = ("" if t.to_top == n or n_park == 0 else
          f" (to the top of p in {t.to_top} of them, the others up to a cell that does not"
          " park)")
    return f"edge: {', '.join(parts)} ({n} strips of d{up}; p* at their ends and middles)"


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


def summary(result: CertifyResult, table: Table, edge: bool = True) -> str:
    """A few lines: counts and areas per verdict, the decided share, the certified edge
    against p*(d) (``edge``), the undecided cells."""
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
    if edge:
        lines.append("  " + tightness_text(tightness(result, table)))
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
