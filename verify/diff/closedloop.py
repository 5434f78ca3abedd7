"""Both tables in the closed loop over the same (d, p) grid, by the batch kernel.

Every cell is run noise-free on the paper layout by
:func:`baliza.verify.sweep.batch.simulate_batch` (the kernel ``baliza sweep``
uses, compiled from each table's own expressions) and classified into
:data:`baliza.verify.sweep.batch.CLASSES`. Cells whose class changed are grouped
by the change (``parked-short -> parked-ok``); each group gets a representative
cell (the one closest to the group's centre) with the ``baliza sim`` command
that replays it for each table.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence

import numpy as np

from baliza.rules.model import Table
from baliza.verify.closedloop.world import Scenario
from baliza.verify.diff.model import CellChange, ClosedLoopDiff
from baliza.verify.diff.source import Side
from baliza.verify.sweep.batch import CLASSES, simulate_batch


def default_grid(old: Table, new: Table, n_d: int = 12, n_p: int = 40
                 ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Section 5's ranges, coarser: d from 0.15 W to 0.40 W, p from the smaller p_min
    of the two tables to 2 L [mm] (``n_d`` x ``n_p`` cells)."""
    from baliza.verify.sweep.grid import default_ranges, linspace

    (d_lo, d_hi, _), (p_lo, p_hi, _) = default_ranges(new)
    (_, _, _), (p_lo_old, _, _) = default_ranges(old)
    return linspace(d_lo, d_hi, n_d), linspace(min(p_lo, p_lo_old), p_hi, n_p)


def _classes(table: Table, cells: Sequence[tuple[float, float]], dt: float,
             t_max: float) -> list[str]:
    run = simulate_batch(table, [Scenario(d, p, dt=dt, t_max=t_max) for d, p in cells],
                         track_clearance=False)
    return [run.outcome_class(i) for i in range(len(cells))]


def closed_loop_diff(o: Side, n: Side, d_values: Sequence[float], p_values: Sequence[float],
                     *, plot: str | os.PathLike[str] | None = None, dt: float = 0.02,
                     t_max: float = 120.0) -> ClosedLoopDiff:
    """Sweep both tables over ``d_values`` x ``p_values`` [mm] and compare the outcomes.

    Parameters
    ----------
    o, n : Side
        OLD and NEW.
    d_values, p_values : sequence of float
        The grid [mm].
    plot : path, optional
        Draw the difference map there (:func:`plot_difference`).
    dt, t_max : float
        Simulator step and time limit [s].
    """
    t0 = time.perf_counter()
    ds, ps = tuple(float(d) for d in d_values), tuple(float(p) for p in p_values)
    cells = [(d, p) for d in ds for p in ps]
    a = _classes(o.table, cells, dt, t_max)
    b = _classes(n.table, cells, dt, t_max)
    groups: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for cell, x, y in zip(cells, a, b, strict=True):
        if x != y:
            groups.setdefault((x, y), []).append(cell)
    span_d = (max(ds) - min(ds)) or 1.0
    span_p = (max(ps) - min(ps)) or 1.0
    changes = []
    for (x, y), cs in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        cd = sum(c[0] for c in cs) / len(cs)
        cp = sum(c[1] for c in cs) / len(cs)
        rep = min(cs, key=lambda c: (math.hypot((c[0] - cd) / span_d, (c[1] - cp) / span_p), c))
        sc = Scenario(*rep, dt=dt, t_max=t_max)
        changes.append(CellChange(x, y, tuple(cs), rep, sc.replay_command(o.replayable),
                                  sc.replay_command(n.replayable)))
    grid_a = tuple(tuple(a[i * len(ps):(i + 1) * len(ps)]) for i in range(len(ds)))
    grid_b = tuple(tuple(b[i * len(ps):(i + 1) * len(ps)]) for i in range(len(ds)))
    out = ClosedLoopDiff(ds, ps, grid_a, grid_b, tuple(changes),
                         {c: a.count(c) for c in CLASSES if c in a},
                         {c: b.count(c) for c in CLASSES if c in b},
                         time.perf_counter() - t0, None if plot is None else os.fspath(plot))
    if plot is not None:
        plot_difference(out, plot, o.table.id, n.table.id)
    return out


def plot_difference(cl: ClosedLoopDiff, path: str | os.PathLike[str], old_name: str,
                    new_name: str) -> None:
    """The difference map: p [mm] along x, d [mm] along y; unchanged cells grey, each
    kind of change (``OLD class -> NEW class``) in its own colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    ds, ps = np.asarray(cl.d_values), np.asarray(cl.p_values)
    g = np.zeros((ds.size, ps.size))
    index = {(d, p): (i, j) for i, d in enumerate(cl.d_values) for j, p in enumerate(cl.p_values)}
    palette = ["#e0e0e0", "#d73027", "#4575b4", "#1a9850", "#fdae61", "#7b3294", "#66c2a5",
               "#f46d43", "#abd9e9", "#542788", "#fee08b"]
    # a change is coloured by what NEW does there (green parked, blue refused, red collision)
    by_new = {"parked-ok": "#1a9850", "parked-short": "#a6d96a", "refused": "#4575b4",
              "collision": "#d73027", "timeout": "#fdae61", "error": "#7b3294"}
    colours = [palette[0]]
    for ch in cl.changes:
        c = by_new.get(ch.new, "")
        colours.append(c if c and c not in colours else
                       next((x for x in palette[1:] if x not in colours), palette[-1]))
    palette = colours + palette[len(colours):]
    for k, ch in enumerate(cl.changes):
        for cell in ch.cells:
            i, j = index[cell]
            g[i, j] = 1 + k % (len(palette) - 1)
    cmap = ListedColormap(palette)

    def edges(v: np.ndarray) -> np.ndarray:
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = (v[1:] + v[:-1]) / 2
        return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])

    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    ax.pcolormesh(edges(ps), edges(ds), g, cmap=cmap, vmin=-0.5, vmax=len(palette) - 0.5,
                  shading="flat")
    handles = [Patch(color=palette[0], label=f"unchanged ({cl.cells - cl.changed})")]
    for k, ch in enumerate(cl.changes):
        handles.append(Patch(color=palette[1 + k % (len(palette) - 1)],
                             label=f"{ch.old} -> {ch.new} ({len(ch.cells)})"))
        ax.plot([ch.representative[1]], [ch.representative[0]], marker="x", color="black")
    ax.set_xlabel("p, gap length [mm]")
    ax.set_ylabel("d, lateral distance [mm]")
    ax.set_title(f"closed-loop outcome, {old_name} -> {new_name} (x: representative cells)")
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
