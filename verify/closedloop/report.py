"""Reporting a counterexample search: replay, rules fired, the report, the text summary.

:func:`replay` re-runs a counterexample, :func:`counterexample_report` describes
it as plain data (rules fired with times, the state at impact, the colliding
shapes, clearances), :func:`plot_counterexample` draws its trajectory and
:func:`format_result` is the CLI's text summary of a
:class:`~baliza.verify.closedloop.search.SearchResult`. Re-exported from
:mod:`.search`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from baliza.rules.model import Table
from baliza.sim import Outcome
from baliza.verify.closedloop.world import build_world, simulate

if TYPE_CHECKING:  # .search imports this module (to re-export it): types only
    from baliza.verify.closedloop.search import Counterexample, SearchResult


def replay(table: Table, cex: Counterexample) -> Outcome:
    """Re-run a counterexample's scenario (recorded)."""
    return simulate(table, cex.scenario, record=True)


def fired_rules(outcome: Outcome) -> list[dict[str, Any]]:
    """The transitions fired, in order: ``[{"t": s, "rule": id, "state": after}]``."""
    tr = outcome.trace
    if tr is None:
        return []
    out = []
    prev = tr.state[0] if tr.state else "?"
    for i, tid in enumerate(tr.transition):
        if tid:
            out.append({"t": float(tr.t[i]), "rule": tid, "from": prev, "to": tr.state[i]})
        prev = tr.state[i]
    return out


def counterexample_report(table: Table, cex: Counterexample) -> dict[str, Any]:
    """Everything a reviewer needs about a counterexample (plain data).

    Keys: ``property, message, values, replay, rules_fired, final_pose,
    impact`` (state, pose, obstacle, contact point, the two shapes as WKT) or
    ``None``, ``min_clearance_mm, acceptance``.
    """
    out = cex.outcome
    data = out.to_json()
    impact = None
    if out.collision is not None:
        from baliza.verify.closedloop.world import vehicle_of

        c = out.collision
        world = build_world(table, cex.scenario)
        veh = vehicle_of(table)
        obstacle = world.obstacle(c.obstacle)
        impact = {
            "t": c.t,
            "state": c.state,
            "last_transition": c.last_transition,
            "pose": {"x_mm": c.pose.x, "y_mm": c.pose.y, "heading_deg": math.degrees(c.pose.phi)},
            "obstacle": c.obstacle,
            "point_mm": list(c.point),
            "vehicle_shape": veh.footprint(c.pose).wkt,
            "obstacle_shape": obstacle.polygon.wkt,
        }
    return {
        "property": cex.property,
        "message": cex.message,
        "values": cex.to_json()["values"],
        "replay": cex.replay,
        "outcome": out.kind,
        "rules_fired": fired_rules(out),
        "final_pose": data["final_pose"],
        "impact": impact,
        "min_clearance_mm": data["min_clearance_mm"],
        "acceptance": data["acceptance"],
        "final": data["final"],
    }


def plot_counterexample(table: Table, cex: Counterexample, path: str) -> Path:
    """The trajectory figure of a counterexample (``sim.plot``)."""
    from baliza.sim import plot

    world = build_world(table, cex.scenario)
    return Path(plot.plot_trajectory(cex.outcome, world, path,
                                     title=f"{table.id}: {cex.property} -- {cex.message}"))


def format_result(result: SearchResult, table: Table) -> str:
    """Human-readable summary of a search (the CLI's text output)."""
    lines = [f"search {result.rules} ({table.id}) by {result.method}, seed {result.seed}: "
             f"{result.examples} simulations ({result.search_examples} searching, "
             f"{result.shrink_examples} shrinking) in {result.seconds:.1f} s",
             f"space:      {result.space.describe()}",
             f"properties: {', '.join(result.properties)}",
             "outcomes:   " + ", ".join(f"{k} {v}" for k, v in sorted(result.outcomes.items()))]
    cex = result.counterexample
    if cex is None:
        limit = {"budget": f"the budget of {result.budget} simulations",
                 "time": f"the time limit of {result.time_s or 0:g} s",
                 "exhausted": "the method's own end"}.get(result.stopped_by, result.stopped_by)
        cut = (f"; {result.interrupted} simulation still running at the limit was stopped "
               "and not judged" if result.interrupted else "")
        lines.append(f"no counterexample found (stopped by {limit}{cut})")
        return "\n".join(lines)
    rep = counterexample_report(table, cex)
    lines.append(f"COUNTEREXAMPLE: {cex.property} violated: {cex.message}")
    lines.append(f"  found after {cex.found_at} simulations"
                 + (", shrunk" if cex.shrunk else ", not shrunk"))
    vals = ", ".join(f"{k}={_fmt(v)}" for k, v in cex.values.items())
    lines.append(f"  values:  {vals}")
    lines.append("  rules fired:")
    for r in rep["rules_fired"]:
        lines.append(f"    {r['t']:8.2f} s  {r['rule']:<16} {r['from']} -> {r['to']}")
    imp = rep["impact"]
    if imp is not None:
        lines.append(f"  impact:  t = {imp['t']:.3f} s in state {imp['state']} (after "
                     f"{imp['last_transition']}), pose x = {imp['pose']['x_mm']:.1f} mm, "
                     f"y = {imp['pose']['y_mm']:.1f} mm, heading "
                     f"{imp['pose']['heading_deg']:.2f} deg")
        lines.append(f"  contact: vehicle with {imp['obstacle']} at ({imp['point_mm'][0]:.1f}, "
                     f"{imp['point_mm'][1]:.1f}) mm")
        lines.append(f"    vehicle  {imp['vehicle_shape']}")
        lines.append(f"    obstacle {imp['obstacle_shape']}")
    fp = rep["final_pose"]
    lines.append(f"  final pose: x = {fp['x_mm']!r} mm, y = {fp['y_mm']!r} mm, heading "
                 f"{fp['heading_deg']!r} deg")
    clear = rep["min_clearance_mm"]
    lines.append("  clearance: " + ", ".join(
        f"{k} {v:.1f} mm" if v is not None else f"{k} n/a" for k, v in clear.items()))
    acc = rep["acceptance"]
    if acc["criteria"]:
        lines.append("  acceptance: " + ", ".join(f"{k} {'ok' if v else 'FAIL'}"
                                                  for k, v in acc["criteria"].items()))
    lines.append(f"  replay:  {cex.replay}")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, tuple):
        return "[" + "; ".join(str(x) for x in v) + "]"
    return str(v)


__all__ = ["counterexample_report", "fired_rules", "format_result", "plot_counterexample",
           "replay"]
