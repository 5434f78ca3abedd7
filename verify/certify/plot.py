"""The certificate's map: cells coloured by verdict, the verifier's p*(d) over it."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from baliza.rules.model import Table
from baliza.verify.certify.cells import VERDICTS, CertifyResult

COLOURS: dict[str, str] = {
    "parks": "#1a9850", "parks-short": "#a6d96a", "refuses": "#bdbdbd", "safe": "#80b1d3",
    "violated": "#d73027", "unknown": "#7b3294",
}


def plot_certificate(result: CertifyResult, path: str | os.PathLike[str], table: Table
                     ) -> dict[str, Any]:
    """Draw the verdict of every cell (p along x, d along y) and the verifier's p*(d).

    Returns
    -------
    dict
        ``{"boundary": (d values, p*) or None, "note": str}`` [mm].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    for c in result.cells:
        d0, d1, p0, p1 = c.box
        ax.add_patch(Rectangle((p0, d0), p1 - p0, d1 - d0, facecolor=COLOURS[c.verdict],
                               edgecolor="white", linewidth=0.2))
    counts = result.counts()
    handles: list[Any] = [Patch(color=COLOURS[v], label=f"{v} ({counts[v]})")
                          for v in VERDICTS if counts[v]]
    s = result.spec
    note = ""
    drawn = None
    try:
        from baliza.verify.geometry import feasibility_boundary

        ds = np.linspace(s.d[0], s.d[1], 14)
        b = feasibility_boundary(table, ds)
        ps = np.asarray(b.p_star, dtype=float)
        (line,) = ax.plot(ps, ds, color="black", lw=2.0, marker=".", label="verifier p*(d)")
        handles.append(line)
        drawn = (ds, ps)
    except Exception as exc:  # noqa: BLE001 - the map is still useful without it
        note = f"verifier boundary not drawn ({type(exc).__name__})"
        handles.append(Patch(color="white", label=note))
    p_min = float(table.constants.get("p_min", math.nan))
    if math.isfinite(p_min):
        handles.append(ax.axvline(p_min, color="tab:blue", ls=":", label="p_min (Eq. 1)"))
    ax.set_xlim(s.p[0], s.p[1])
    ax.set_ylim(s.d[0], s.d[1])
    ax.set_xlabel("p, gap length [mm]")
    ax.set_ylabel("d, lateral distance [mm]")
    from baliza.verify.certify.report import uncertainty_text

    ax.set_title(f"{table.id}: certified verdicts, every start {s.start[0]:g}..{s.start[1]:g} mm"
                 f" and scan phase, {uncertainty_text(s)} "
                 f"({100 * result.decided_fraction():.1f} % decided)", fontsize=9)
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {"boundary": drawn, "note": note}
