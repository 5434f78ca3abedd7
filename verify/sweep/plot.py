"""The (d, p) outcome map of a sweep, drawn like the paper's Fig. 9."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.rules.model import Table
from baliza.verify.sweep.batch import CLASSES
from baliza.verify.sweep.grid import SweepResult

FloatArray = NDArray[np.float64]


# ------------------------------------------------------------------ the map
def plot_map(result: SweepResult, path: str | os.PathLike[str], table: Table,
             boundary: bool = True) -> dict[str, Any]:
    """Draw the (d, p) outcome map like the paper's Fig. 9, with the verifier's boundary.

    p runs along x, d along y; every cell is coloured by its outcome class.
    When :func:`verify.geometry.feasibility_boundary` is available, its
    p*(d) is drawn over the map (a note in the legend otherwise); p_min
    (Eq. 1) and p_min + 110 mm (section 5) are marked.

    Returns
    -------
    dict
        ``{"boundary": ndarray or None, "note": str}``: the verifier's p*(d)
        [mm] at the d values where it was computed (NaN elsewhere).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    spec = result.spec
    g = result.grid().astype(float)
    g[g < 0] = np.nan
    colours = ["#1a9850", "#a6d96a", "#bdbdbd", "#d73027", "#fdae61", "#7b3294"]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(-0.5, len(CLASSES) + 0.5), cmap.N)
    ps = np.asarray(spec.p_values)
    ds = np.asarray(spec.d_values)
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    ax.pcolormesh(_edges(ps), _edges(ds), g, cmap=cmap, norm=norm, shading="flat")
    handles: list[Any] = [Patch(color=colours[i], label=c) for i, c in enumerate(CLASSES)
                          if np.any(g == i)]
    p_min = float(table.constants.get("p_min", math.nan))
    drawn = None
    note = ""
    if boundary:
        try:
            from baliza.verify.geometry import feasibility_boundary

            # the verifier is exact but not cheap: at most 14 d values, joined by a line
            pick = np.unique(np.linspace(0, ds.size - 1, min(ds.size, 14)).round().astype(int))
            b = feasibility_boundary(table, ds[pick])
            drawn = np.full(ds.size, np.nan)
            drawn[pick] = np.asarray(b.p_star, dtype=float)
            (line,) = ax.plot(drawn[pick], ds[pick], color="black", lw=2.0, marker=".",
                              label="verifier p*(d)")
            handles.append(line)
        except Exception as exc:  # noqa: BLE001 - the map is still useful without it
            note = f"verifier boundary not drawn ({type(exc).__name__})"
            handles.append(Patch(color="white", label=note))
    if math.isfinite(p_min):
        handles.append(ax.axvline(p_min, color="tab:blue", ls=":", label="p_min (Eq. 1)"))
        handles.append(ax.axvline(p_min + 110.0, color="tab:blue", ls="--",
                                  label="p_min + 110 mm (paper)"))
    ax.set_xlabel("p, gap length [mm]")
    ax.set_ylabel("d, lateral distance [mm]")
    noise = "noise" if spec.noise else "noise-free"
    ax.set_title(f"{table.id}: outcome over (d, p), {spec.seeds} run(s) per cell, {noise}")
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    ax.set_xlim(_edges(ps)[0], _edges(ps)[-1])
    ax.set_ylim(_edges(ds)[0], _edges(ds)[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {"boundary": drawn, "note": note}


def _edges(v: FloatArray) -> FloatArray:
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

