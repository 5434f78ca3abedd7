"""``baliza sweep``: the (d, p) map of the paper's Fig. 9 for a rule table.

Exit codes: 0 when the sweep ran (whatever the outcomes), 2 on invalid input.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

EXIT_OK = 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a rule table over a (d, p) grid (the paper's Fig. 9)",
        description="Run RULES by the batch kernel on the paper layout for every (d, p) cell "
        "and classify each run: parked-ok, parked-short, refused, collision, timeout, error. "
        "Defaults (section 5): d from 0.15 W to 0.40 W in 1 mm steps, p from p_min to 2 L in "
        "100 steps, noise off, one run per cell, the first laser scan at t = 0.",
    )
    p.add_argument("rules", metavar="RULES", help="rule file or bundled table name")
    p.add_argument("--d", metavar="A:B:N", help="lateral distances [mm]: N values from A to B "
                   "(default: 0.15 W to 0.40 W in 1 mm steps)")
    p.add_argument("--p", metavar="A:B:N", help="gap lengths [mm]: N values from A to B "
                   "(default: p_min to 2 L, 100 values)")
    p.add_argument("--seeds", type=int, default=1, metavar="K",
                   help="runs per cell (seeds 0..K-1); the CSV then holds rates")
    p.add_argument("--noise", action="store_true", help="sensor noise on (default off)")
    p.add_argument("--scan-phase", default="0", metavar="S|random",
                   help="time of the first laser scan of every run [s], in [0, 0.1) (default "
                   "0), or 'random': a phase per run drawn from its seed and cell (numpy "
                   "default_rng([seed, bits(d), bits(p)]), times 0.1 s); the CSV records "
                   "each run's phase and the seed-0 run's replay command")
    p.add_argument("--world", action="append", default=[], metavar="KEY=VALUE",
                   help="paper-layout option, as for 'baliza sim'")
    p.add_argument("--dt", type=float, default=0.02, help="simulator step [s]")
    p.add_argument("--t-max", type=float, default=120.0, help="time limit [s]")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: the CPU count)")
    p.add_argument("--chunk", type=int, default=None, metavar="CELLS",
                   help="cells per batch (default: about two chunks per worker)")
    p.add_argument("--backend", choices=("local", "dask"), default="local",
                   help="local worker processes or a Dask cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (default: a LocalCluster)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the Dask scheduler before giving up (default 10)")
    p.add_argument("--out", metavar="FILE.csv", help="CSV of the cells (appended per chunk)")
    p.add_argument("--resume", action="store_true",
                   help="keep the cells already in --out and run only the missing ones")
    p.add_argument("--plot", metavar="FILE.png", help="the outcome map with the verifier's "
                   "feasibility boundary")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def parse_range(text: str, what: str) -> tuple[float, float, int]:
    """``"A:B:N"`` (or ``"A"``) -> ``(A, B, N)``; raises ``UsageError``."""
    from baliza.main import UsageError

    parts = text.split(":")
    try:
        if len(parts) == 1:
            a = float(parts[0])
            lo, hi, n = a, a, 1
        elif len(parts) == 3:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            raise ValueError
    except ValueError:
        raise UsageError(f"--{what} must be A:B:N (numbers, N an integer), got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or n < 1 or n > 100_000:
        raise UsageError(f"--{what}: A and B must be finite and 1 <= N <= 100000")
    if what == "p" and min(lo, hi) <= 0:
        raise UsageError("--p values must be positive")
    if what == "d" and min(lo, hi) <= 0:
        raise UsageError("--d values must be positive (the paper layout needs d > 0)")
    return lo, hi, n


def parse_phase(text: str) -> float | str:
    """``--scan-phase``: a number in ``[0, 0.1)`` [s] or ``"random"``; raises ``UsageError``."""
    from baliza.main import UsageError
    from baliza.verify.sweep.grid import RANDOM, SCAN_PERIOD

    if text.strip().lower() == RANDOM:
        return RANDOM
    try:
        phase = float(text)
    except ValueError:
        raise UsageError(f"--scan-phase: must be a number in [0, {SCAN_PERIOD:g}) s or "
                         f"'{RANDOM}', got {text!r}") from None
    if not (math.isfinite(phase) and 0.0 <= phase < SCAN_PERIOD):
        raise UsageError(f"--scan-phase: must be in [0, {SCAN_PERIOD:g}) s (or '{RANDOM}'), "
                         f"got {text!r}")
    return phase + 0.0  # -0.0 -> 0.0


def cmd_sweep(args: argparse.Namespace) -> int:
    from baliza.main import UsageError
    from baliza.rules import load
    from baliza.verify.sweep.grid import ResumeMismatch, sweep

    d_range, p_range = _check_options(args)
    table = load(args.rules)
    spec, workers = _spec(args, table, d_range, p_range)
    executor = _executor(args, workers)
    show = sys.stderr.isatty() and not args.quiet
    try:
        result = sweep(spec, out=args.out, resume=args.resume, workers=workers,
                       chunk=args.chunk, executor=executor, progress=show)
    except ResumeMismatch as exc:
        raise UsageError(f"--resume: {exc}") from None
    _report(args, result, table)
    return EXIT_OK


Range = tuple[float, float, int]


def _check_options(args: argparse.Namespace) -> tuple[Range | None, Range | None]:
    """Every option that needs no table, before the table is loaded."""
    from baliza.commands import _options as opt
    from baliza.main import UsageError

    d_range = parse_range(args.d, "d") if args.d else None
    p_range = parse_range(args.p, "p") if args.p else None
    args.scan_phase = parse_phase(args.scan_phase)
    opt.integer("seeds", args.seeds, lo=1, hi=opt.MAX_RUNS)
    opt.time_step(args.dt, args.t_max)
    opt.integer("chunk", args.chunk, lo=1, hi=opt.MAX_RUNS)
    opt.integer("workers", args.workers, lo=1, hi=1024)
    opt.number("connect_timeout", args.connect_timeout, positive=True, hi=3600.0)
    if args.out and not args.out.lower().endswith(".csv"):
        raise UsageError(f"--out: {args.out} must end in .csv")
    opt.output_file("out", args.out)
    opt.plot_file("plot", args.plot)
    if args.resume and not args.out:
        raise UsageError("--resume needs --out FILE.csv")
    if args.scheduler and args.backend != "dask":
        raise UsageError("--scheduler needs --backend dask")
    return d_range, p_range


def _spec(args: argparse.Namespace, table: Any, d_range: Range | None,
          p_range: Range | None) -> tuple[Any, int]:
    """The sweep of the command line (the table's section-5 ranges where none is given)
    and the worker count; the number of runs is bounded."""
    import os

    from baliza.commands import _options as opt
    from baliza.main import UsageError
    from baliza.verify.closedloop.world import parse_world_options
    from baliza.verify.sweep.grid import SweepSpec, default_ranges, linspace

    d_default, p_default = default_ranges(table)
    d_lo, d_hi, n_d = d_range or d_default
    p_lo, p_hi, n_p = p_range or p_default
    runs = n_d * n_p * args.seeds
    if runs > opt.MAX_RUNS:
        raise UsageError(f"{n_d:,} x {n_p:,} cells x {args.seeds:,} seeds = {runs:,} runs; at "
                         f"most {opt.MAX_RUNS:,} per sweep (split the grid)")
    try:
        world = parse_world_options(args.world)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    spec = SweepSpec(args.rules, linspace(d_lo, d_hi, n_d), linspace(p_lo, p_hi, n_p),
                     seeds=args.seeds, noise=args.noise, world=tuple(sorted(world.items())),
                     dt=args.dt, t_max=args.t_max, scan_phase=args.scan_phase)
    return spec, workers


def _executor(args: argparse.Namespace, workers: int) -> Any:
    """``None`` (local processes) or the Dask executor, its scheduler reached now."""
    from baliza.main import UsageError

    if args.backend != "dask":
        return None
    from baliza.verify.sweep.executors import (
        DaskUnavailable,
        SchedulerUnreachable,
        dask_executor,
    )

    try:
        return dask_executor(args.scheduler, workers=workers,
                             connect_timeout=args.connect_timeout)
    except (DaskUnavailable, SchedulerUnreachable) as exc:
        raise UsageError(str(exc)) from None


def _report(args: argparse.Namespace, result: Any, table: Any) -> None:
    from baliza.verify.sweep.plot import plot_map

    if args.resume:
        print(f"resumed {result.resumed} cells from {args.out}"
              + (f"; dropped {result.dropped} rows (a torn last line, rows that do not parse, "
                 "duplicates or cells not in this grid): run again" if result.dropped else ""))
    print(summary(result, table))
    if args.plot:
        info = plot_map(result, args.plot, table)
        if info["note"]:
            print(f"note: {info['note']}")
        b = info["boundary"]
        if b is not None:
            print(boundary_comparison(result, table, b))
        print(f"map: {args.plot}")
    if args.out:
        print(f"csv: {args.out}")


def summary(result: Any, table: Any) -> str:
    """A few lines: counts per class, the smallest parked-ok p against p_min."""
    import numpy as np

    counts = result.counts()
    total = sum(counts.values())
    lines = [f"{total} cells ({result.ran} run now, {result.seconds:.1f} s): "
             + ", ".join(f"{k} {v}" for k, v in counts.items() if v)]
    p_min = float(table.constants.get("p_min", math.nan))
    ds = np.asarray(result.spec.d_values)
    lines.append(f"p_min (Eq. 1) = {p_min:.1f} mm; paper: parking works from p_min + 110 mm")
    for label, classes in (("parked", ("parked-ok", "parked-short")),
                           ("parked-ok", ("parked-ok",))):
        ok = result.smallest_p(classes)
        fin = np.isfinite(ok)
        if not fin.any():
            lines.append(f"{label}: no cell")
            continue
        best = float(np.nanmin(ok))
        lines.append(f"{label}: smallest p {best:.1f} mm = p_min + {best - p_min:.1f} mm; "
                     f"for d {ds[fin][0]:.1f} mm from p {ok[fin][0]:.1f}, for d "
                     f"{ds[fin][-1]:.1f} mm from p {ok[fin][-1]:.1f} mm")
    return "\n".join(lines)


def boundary_comparison(result: Any, table: Any, p_star: Any) -> str:
    """How the empirical smallest parked-ok p(d) compares with the verifier's p*(d)."""
    import numpy as np

    ps = np.asarray(result.spec.p_values)
    step = float(ps[1] - ps[0]) if ps.size > 1 else 0.0
    p_min = float(table.constants.get("p_min", math.nan))
    lines = []
    if np.isfinite(p_star).any():
        lines.append(f"verifier p*(d) - p_min in [{np.nanmin(p_star) - p_min:.1f}, "
                     f"{np.nanmax(p_star) - p_min:.1f}] mm")
    for label, classes in (("parked", ("parked-ok", "parked-short")),
                           ("parked-ok", ("parked-ok",))):
        ok = result.smallest_p(classes)
        both = np.isfinite(ok) & np.isfinite(p_star)
        if not both.any():
            lines.append(f"{label} vs verifier: no d where both find a feasible p")
            continue
        diff = ok[both] - p_star[both]
        lines.append(f"{label} smallest p minus verifier p*(d) over {int(both.sum())} d: mean "
                     f"{diff.mean():+.1f}, min {diff.min():+.1f}, max {diff.max():+.1f} mm "
                     f"(p grid step {step:.1f} mm)")
    return "\n".join(lines)
