"""The feasibility boundary ``p*(d)``: the smallest gap at which the start guard admits
the maneuver and the body swept along both ideal arcs clears everything, in plain floats
(:func:`feasibility_boundary`), and the result ``geometry.boundary`` comparing it with the
paper's "from p_min + 110 mm", replayed in the simulator on both sides.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from baliza.rules.model import Table
from baliza.verify.geometry.floats import Floats, first
from baliza.verify.geometry.replay import simulate
from baliza.verify.geometry.run import Run, location
from baliza.verify.geometry.spec import GeometryConfig, read_spec
from baliza.verify.results import Result, Verdict

PAPER_MARGIN = 110.0  # [mm] section 5: "only from p = p_min + 110 mm it is possible to park"


@dataclass(frozen=True)
class Boundary:
    """The feasibility boundary p*(d) of a table (arrays for a sweep plot) [mm].

    Attributes
    ----------
    d : ndarray
        Lateral gaps [mm].
    p_star : ndarray
        Smallest p at which the start guard admits the maneuver and the swept body
        clears everything along both arcs (NaN: none in the p range) [mm].
    p_guard : ndarray
        Smallest p the start guard admits [mm].
    p_clear : ndarray
        Smallest p at which the ideal arcs clear everything (guard ignored) [mm].
    p_min : float
        Eq. 1 [mm].
    binding : list of str
        Which condition sets p*: ``"start guard"``, ``"clearance"``, ``"both"``, ``"none"``.
    monotone : ndarray of bool
        Whether feasibility holds on the whole grid above p* (one interval).
    """

    d: np.ndarray
    p_star: np.ndarray
    p_guard: np.ndarray
    p_clear: np.ndarray
    p_min: float
    binding: list[str]
    monotone: np.ndarray

    @property
    def margin(self) -> np.ndarray:
        """``p*(d) - p_min`` [mm]."""
        return self.p_star - self.p_min


def feasibility_boundary(table: Table, d_values: Iterable[float], *,
                         config: GeometryConfig | None = None) -> Boundary:
    """The smallest feasible gap p*(d) for each lateral gap d, in plain floats.

    Feasible = the start guard admits (d, p) (evaluated on the table's own
    latch, in floats) and the body swept along both ideal arcs overlaps none of
    the front car, the rear car and the kerb (exact decision of
    :mod:`verify.geometry.plane`; touching allowed, as at F).

    Parameters
    ----------
    table : Table
    d_values : iterable of float
        Lateral gaps [mm].
    config : GeometryConfig, optional

    Returns
    -------
    Boundary
    """
    cfg = config or GeometryConfig()
    sp = read_spec(table, cfg)
    fl = Floats(sp)
    ds = np.asarray(list(d_values), dtype=float)
    out_s, out_g, out_c, mono, binding = [], [], [], [], []
    for d in ds:
        def adm(p: float, d: float = float(d)) -> bool:
            return fl.at(d, p, with_switch=False).admitted

        def clr(p: float, d: float = float(d)) -> bool:
            q = fl.at(d, p, with_switch=False)
            return q.error is None and fl.clear(q)[0]

        def feas(p: float, d: float = float(d)) -> bool:
            return adm(p, d) and clr(p, d)

        ps = first(feas, sp.p_lo, sp.p_hi)
        pg = first(adm, sp.p_lo, sp.p_hi)
        pc = first(clr, sp.p_lo, sp.p_hi)
        out_s.append(math.nan if ps is None else ps)
        out_g.append(math.nan if pg is None else pg)
        out_c.append(math.nan if pc is None else pc)
        if ps is None:
            binding.append("none")
            mono.append(True)
            continue
        grid = np.linspace(ps, sp.p_hi, 25)
        mono.append(all(feas(float(x)) for x in grid))
        eg = pg is not None and abs(ps - pg) < 1e-3
        ec = pc is not None and abs(ps - pc) < 1e-3
        binding.append("both" if eg and ec else "start guard" if eg else "clearance" if ec
                       else "interplay")
    return Boundary(ds, np.array(out_s), np.array(out_g), np.array(out_c), sp.p_min, binding,
                    np.array(mono, dtype=bool))


def boundary_result(run: Run) -> Result:
    """The result ``geometry.boundary`` (severity ``info``) at ``GeometryConfig.boundary_d``."""
    sp = run.sp
    t0 = time.perf_counter()
    fr = sp.cfg.boundary_d
    bd = feasibility_boundary(sp.table, [f * sp.W for f in fr], config=sp.cfg)
    rows: list[dict[str, Any]] = []
    for i, f in enumerate(fr):
        rows.append({
            "d_over_W": f, "d": float(bd.d[i]),
            "p_star": _nn(bd.p_star[i]), "p_star_minus_p_min": _nn(bd.margin[i]),
            "p_guard_minus_p_min": _nn(bd.p_guard[i] - sp.p_min),
            "p_clear_minus_p_min": _nn(bd.p_clear[i] - sp.p_min),
            "binding": bd.binding[i], "monotone": bool(bd.monotone[i]),
        })
    marg = bd.margin[np.isfinite(bd.margin)]
    details: dict[str, Any] = {"p_min": sp.p_min, "paper_margin_mm": PAPER_MARGIN, "rows": rows,
                               "p_range": [sp.p_lo, sp.p_hi]}
    if marg.size:
        inc = bool(np.all(np.diff(bd.p_star[np.isfinite(bd.p_star)]) >= -1e-6))
        mid = rows[fr.index(0.25)] if 0.25 in fr else rows[len(rows) // 2]
        details.update({"margin_min": float(marg.min()), "margin_max": float(marg.max()),
                        "increasing_in_d": inc})
        msg = (f"p*(d) - p_min ranges from {marg.min():.1f} mm to {marg.max():.1f} mm over "
               f"d = {fr[0]:.2f} W .. {fr[-1]:.2f} W ("
               + ", ".join(f"{r['d_over_W']:.2f} W: {_fmt(r['p_star_minus_p_min'])}" for r in rows)
               + f"); the paper reports parking only from p_min + {PAPER_MARGIN:.0f} mm; at "
               f"d = {mid['d_over_W']:.2f} W the boundary is p_min + "
               f"{_fmt(mid['p_star_minus_p_min'])} mm; "
               + ("bigger d needs bigger p (Fig. 9 trend)" if inc else
                  "p* does not grow with d (unlike Fig. 9)")
               + "; set by: " + ", ".join(sorted(set(bd.binding))))
    else:
        msg = "no (d, p) in the domain is feasible"
    if run.replay:
        details["replay"] = _boundary_replay(run, bd)
    return Result("geometry.boundary", "geometry.boundary", Verdict.PROVED,
                  location(sp.start.guard_loc), msg, severity="info",
                  seconds=time.perf_counter() - t0, details=details)


def _nn(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _fmt(x: float | None) -> str:
    return "none" if x is None else f"{x:.1f}"


def _boundary_replay(run: Run, bd: Boundary) -> list[dict[str, Any]]:
    sp = run.sp
    rows = []
    picks = [0, len(bd.d) // 2, len(bd.d) - 1] if len(bd.d) > 2 else list(range(len(bd.d)))
    for i in sorted(set(picks)):
        ps = bd.p_star[i]
        if not math.isfinite(ps):
            continue
        for off in sp.cfg.replay_offsets:
            p = float(min(max(ps + off, sp.p_lo), sp.p_hi))
            d = float(bd.d[i])
            q = run.fl.at(d, p, with_switch=False)
            ok, _ = run.fl.clear(q) if q.error is None else (False, {})
            says = ("refused by the start guard" if not q.admitted
                    else "clears" if ok else "collides")
            rows.append({"d": d, "p": p, "p_minus_p_star": p - ps, "geometry": says,
                         "simulated": simulate(sp, d, p)})
    return rows
