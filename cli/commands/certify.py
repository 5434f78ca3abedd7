"""``baliza certify``: a proof over the closed loop, cell by cell of (d, p).

Exit codes: 0 when every cell is decided and none is violated, 1 when a cell is
violated (a replayed counterexample), 3 when some cell is unknown and none is
violated, 2 on invalid input, 4 on an internal error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "certify",
        help="prove a verdict for every run of every (d, p) cell (the certified Fig. 9)",
        description="Cut the (d, p) domain into cells and, for each, prove by interval "
        "reachability of the closed loop (the table's own guards in interval arithmetic, "
        "exact-arc enclosures, laser readings bounded from the pose) a verdict for every run "
        "that starts in it: every d and p of the cell, every start in --start, every scan "
        "phase; noise-free sensors. Verdicts: parks, parks-short, refuses, safe, violated "
        "(with a replayed reference run), unknown (with the reason). Exit 1 on a violated "
        "cell, 3 on an unknown one, else 0.",
    )
    p.add_argument("rules", metavar="RULES", help="rule file or bundled table name")
    p.add_argument("--d", metavar="A:B", help="lateral distances [mm] (default: 0.15 W to "
                   "0.40 W, section 5)")
    p.add_argument("--p", metavar="A:B", help="gap lengths [mm] (default: p_min to 2 L)")
    p.add_argument("--cell", type=float, default=2.5, metavar="MM",
                   help="side of the first cells [mm]")
    p.add_argument("--min-cell", type=float, default=1.25, metavar="MM",
                   help="smallest side a cell is split to [mm]")
    p.add_argument("--start", metavar="A:B", default="239:241",
                   help="start positions: the moving car's front bumper this far ahead of the "
                   "rear car's rear bumper [mm] (the sim default is 240)")
    p.add_argument("--scan-phase", metavar="A:B", default="0:0.1",
                   help="times of the first laser scan [s], A <= phase < B, within [0, 0.1): "
                   "every phase in the range is covered")
    p.add_argument("--start-lateral", metavar="A:B", default="0:0",
                   help="lateral offsets of the start [mm], towards the road (A = B: one "
                   "value)")
    p.add_argument("--start-heading", metavar="A:B", default="0:0",
                   help="start headings [deg] (A = B: one value)")
    p.add_argument("--laser-error", metavar="MM[,REL]|datasheet", default=None,
                   help="bounded laser error per reading: up to max(MM, REL x range) "
                   "(datasheet: 10 mm below 1 m, 1 %% above = 10,0.01); default none")
    p.add_argument("--compass-error", metavar="DEG", type=float, default=0.0,
                   help="bounded compass error per reading [deg] (default 0)")
    p.add_argument("--odometer-error", metavar="REL", type=float, default=0.0,
                   help="bounded odometer scale error per step, relative (e.g. 0.01; default 0)")
    p.add_argument("--budget", type=int, default=5000, metavar="CELLS",
                   help="most cells analysed (splits included); the rest is unknown")
    p.add_argument("--witness-runs", type=int, default=6, metavar="N",
                   help="reference runs tried in a cell whose contact stays possible")
    p.add_argument("--witness-screen", type=int, default=128, metavar="N",
                   help="noise-free batch-kernel runs screened first in such a cell; those "
                   "that collide or err are replayed in the reference simulator (0: none)")
    p.add_argument("--witness-rounds", type=int, default=3, metavar="N",
                   help="rounds of the screen guided by the clearance, in a cell where "
                   "none of its runs collided or erred: 16 runs near each of the 4 "
                   "that came closest to an obstacle, in a shrinking neighbourhood "
                   "(0: none)")
    p.add_argument("--no-fine-pass", dest="fine_pass", action="store_false",
                   help="skip the fine pass: the cells of --min-cell where a contact or "
                   "error stays possible are otherwise analysed once more, with finer "
                   "joins and slices, before the counterexample search")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: the CPU count)")
    p.add_argument("--backend", choices=("local", "dask"), default="local",
                   help="local worker processes or a Dask cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (default: a LocalCluster)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the Dask scheduler before giving up (default 10)")
    p.add_argument("--json", action="store_true", help="the whole certificate as JSON")
    p.add_argument("--sarif", metavar="FILE", help="violated and unknown cells as SARIF 2.1.0")
    p.add_argument("--plot", metavar="FILE", help="the verdict map with the verifier's p*(d)")
    p.set_defaults(func=cmd_certify)


def _range(text: str | None, what: str, point: bool = False) -> tuple[float, float] | None:
    from baliza.main import UsageError

    if text is None:
        return None
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"--{what} must be A:B (numbers), got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and (lo <= hi if point else lo < hi)):
        raise UsageError(f"--{what}: A and B must be finite with A {'<=' if point else '<'} B")
    if what in ("d", "p") and lo <= 0:
        raise UsageError(f"--{what} values must be positive")
    return lo, hi


def _check(args: argparse.Namespace) -> tuple[Any, Any, tuple[float, float]]:
    from baliza.commands import _options as opt
    from baliza.main import UsageError

    d, p = _range(args.d, "d"), _range(args.p, "p")
    start = _range(args.start, "start")
    assert start is not None
    opt.number("cell", args.cell, positive=True, hi=10_000.0)
    opt.number("min_cell", args.min_cell, positive=True, hi=10_000.0)
    if args.min_cell > args.cell:
        raise UsageError("--min-cell must not exceed --cell")
    opt.integer("budget", args.budget, lo=1, hi=10_000_000)
    opt.integer("witness_runs", args.witness_runs, lo=0, hi=10_000)
    # a job screens 16 cells in one batch: 10 000 each is 160 000 lanes
    opt.integer("witness_screen", args.witness_screen, lo=0, hi=10_000)
    opt.integer("witness_rounds", args.witness_rounds, lo=0, hi=100)
    opt.integer("workers", args.workers, lo=1, hi=1024)
    opt.number("connect_timeout", args.connect_timeout, positive=True, hi=3600.0)
    opt.plot_file("plot", args.plot)
    opt.output_file("sarif", args.sarif)
    if args.scheduler and args.backend != "dask":
        raise UsageError("--scheduler needs --backend dask")
    return d, p, start


def _errors(args: argparse.Namespace) -> dict[str, float]:
    """The error bounds of the options, in the units of :class:`CertifySpec`."""
    from baliza.commands import _options as opt
    from baliza.main import UsageError

    out = {"laser_abs": 0.0, "laser_rel": 0.0}
    text = args.laser_error
    if text is not None:
        if text.strip() == "datasheet":
            out = {"laser_abs": 10.0, "laser_rel": 0.01}
        else:
            parts = text.split(",")
            try:
                if len(parts) > 2:
                    raise ValueError
                vals = [float(x) for x in parts]
            except ValueError:
                raise UsageError("--laser-error must be MM, MM,REL or 'datasheet', got "
                                 f"{text!r}") from None
            if not all(math.isfinite(v) and v >= 0 for v in vals) or \
                    (len(vals) == 2 and vals[1] >= 1):
                raise UsageError("--laser-error: MM >= 0 and 0 <= REL < 1")
            out = {"laser_abs": vals[0], "laser_rel": vals[1] if len(vals) == 2 else 0.0}
    opt.number("compass_error", args.compass_error, lo=0.0, hi=45.0)
    opt.number("odometer_error", args.odometer_error, lo=0.0, hi=0.5)
    out["compass"] = math.radians(args.compass_error)
    out["odometer_rel"] = float(args.odometer_error)
    return out


def _phases(text: str, dt: float = 0.02, period: float = 0.1) -> tuple[int, ...]:
    """The scan-phase indices of ``--scan-phase A:B``: the steps (of ``dt`` [s]) on which
    the first scan of a phase in ``[A, B)`` falls (the simulator scans at the first step
    at or after the scan time)."""
    from baliza.main import UsageError

    span = _range(text, "scan-phase")
    assert span is not None
    lo, hi = span
    if not (0.0 <= lo < hi <= period):
        raise UsageError(f"--scan-phase: need 0 <= A < B <= {period:g}")

    def step(phase: float) -> int:
        return max(0, math.ceil(phase / dt - 1e-9 / dt))

    return tuple(range(step(lo), step(hi - 1e-7) + 1))


def _dask(scheduler: str | None, workers: int, connect_timeout: float) -> Any:
    """The Dask runner, its scheduler reached now (a usage error if it cannot be)."""
    from baliza.main import UsageError
    from baliza.verify.certify.cells import dask_runner
    from baliza.verify.sweep.executors import SchedulerUnreachable

    try:
        return dask_runner(scheduler, workers, connect_timeout)
    except ImportError:
        raise UsageError("the dask backend needs 'pip install baliza[dask]'") from None
    except SchedulerUnreachable as exc:
        raise UsageError(str(exc)) from None


def cmd_certify(args: argparse.Namespace) -> int:
    from baliza.rules import load
    from baliza.verify.certify.cells import (
        CertifySpec,
        certify,
        default_domain,
        grid_size,
        local_runner,
    )
    from baliza.verify.progress import Progress, showing

    d, p, start = _check(args)
    phases = _phases(args.scan_phase)
    lateral = _range(args.start_lateral, "start-lateral", point=True)
    heading_deg = _range(args.start_heading, "start-heading", point=True)
    assert lateral is not None and heading_deg is not None  # the options have defaults
    if max(abs(v) for v in heading_deg) > 45.0:
        from baliza.main import UsageError

        raise UsageError("--start-heading must lie within [-45, 45] deg")
    errors = _errors(args)
    table = load(args.rules)
    if d is None or p is None:
        dd, pp = default_domain(table)
        d = d if d is not None else dd
        p = p if p is not None else pp
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    spec = CertifySpec(args.rules, d, p, cell=args.cell, min_cell=args.min_cell, start=start,
                       budget=args.budget, witness_runs=args.witness_runs,
                       witness_screen=args.witness_screen,
                       witness_rounds=args.witness_rounds, phases=phases,
                       lateral=lateral, heading=(math.radians(heading_deg[0]),
                                                 math.radians(heading_deg[1])),
                       laser_abs=errors["laser_abs"], laser_rel=errors["laser_rel"],
                       compass=errors["compass"], odometer_rel=errors["odometer_rel"],
                       fine_pass=args.fine_pass)
    if (first := grid_size(spec)) > spec.budget:  # what certify() refuses, in words
        from baliza.main import UsageError

        raise UsageError(f"--cell {args.cell:g} cuts the domain into {first} "
                         f"cells, more than --budget {spec.budget} analysed cells: raise "
                         "--budget or --cell")
    runner = (_dask(args.scheduler, workers, args.connect_timeout) if args.backend == "dask"
              else local_runner(workers))
    with showing(Progress(sys.stderr)):
        result = certify(spec, table, runner=runner, workers=workers)
    if args.plot:
        from baliza.verify.certify.plot import plot_certificate

        plot_certificate(result, args.plot, table)
    if args.sarif:
        from baliza.verify.certify.report import sarif

        with open(args.sarif, "w", encoding="utf-8") as fh:
            json.dump(sarif(result), fh, indent=2)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        from baliza.verify.certify.report import summary

        print(summary(result, table))
        if args.plot:
            print(f"map: {args.plot}")
    sys.stdout.flush()
    return result.exit_code()
