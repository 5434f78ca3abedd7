"""``baliza diff OLD NEW``: what changed between two rule tables, and whether it matters.

OLD and NEW are bundled table names, rule files or ``REV:PATH`` (read with
``git show``). The work is :func:`baliza.verify.diff.diff_tables`; this module
checks the options, renders the report and returns the exit code: 0 no
behavioural difference (proved), 1 a difference found (replayed), 2 invalid
input, 3 undecided.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_RLIMIT


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "diff", help="semantic diff of two rule tables (declarations, per-state behaviour by "
        "z3, check verdicts, closed loop)",
        description="Compare OLD with NEW: changed declarations and structure; per state, "
        "every way the two tables can behave differently (each with a witness replayed by "
        "both reference engines) or a proof that they cannot; whether each difference is "
        "reachable; the verdicts of 'baliza check' that changed; with --closed-loop the "
        "(d, p) cells whose closed-loop outcome changed. OLD and NEW are table names, files "
        "or REV:PATH (git show).",
        epilog="exit codes: 0 no behavioural difference (proved), 1 a difference found, "
        "2 invalid input, 3 undecided, 4 internal error")
    p.add_argument("old", metavar="OLD", help="rule file, bundled table name or REV:PATH")
    p.add_argument("new", metavar="NEW", help="rule file, bundled table name or REV:PATH")
    p.add_argument("--format", choices=("text", "json", "sarif"), default="text",
                   help="report format")
    p.add_argument("--output", "-o", metavar="FILE", help="write the report to FILE")
    p.add_argument("--depth", type=int, default=10, metavar="K",
                   help="bound of the lockstep search for a reachable difference, in ticks "
                   "(and of check's bounded model checking)")
    p.add_argument("--rlimit", type=int, default=DEFAULT_RLIMIT, metavar="N",
                   help="budget of one solver query in z3 resource units (deterministic; "
                   "0 = unlimited)")
    p.add_argument("--timeout", type=float, default=DEFAULT_BACKSTOP, metavar="S",
                   help="wall-clock backstop of one solver query [s]")
    p.add_argument("--max-step", action=argparse.BooleanOptionalAction, default=True,
                   help="assume every input changes by at most its declared max_step per "
                   "tick, as baliza check does (default: on; --no-max-step allows any jump)")
    p.add_argument("--odometer", metavar="INPUT",
                   help="assume INPUT moves with the sign of the commanded speed")
    p.add_argument("--no-missing", action="store_true",
                   help="do not model missing readings")
    p.add_argument("--no-verdicts", action="store_true",
                   help="do not list the changed verdicts of 'baliza check' (the analyses "
                   "still run: reachability needs them)")
    p.add_argument("--closed-loop", action="store_true",
                   help="sweep both tables over the same (d, p) grid (batch kernel, "
                   "noise-free) and report the cells whose outcome changed")
    p.add_argument("--d", metavar="A:B:N", help="closed loop: lateral distances [mm] "
                   "(default: 0.15 W to 0.40 W, 12 values)")
    p.add_argument("--p", metavar="A:B:N", help="closed loop: gap lengths [mm] (default: the "
                   "smaller p_min to 2 L, 40 values)")
    p.add_argument("--grid", metavar="NDxNP", help="closed loop: the default ranges with ND x "
                   "NP cells (e.g. 12x40)")
    p.add_argument("--plot", metavar="FILE.png", help="closed loop: the difference map")
    p.add_argument("--strict", action="store_true",
                   help="declaration, structure and verdict changes also exit 1")
    p.add_argument("--verbose", "-v", action="store_true",
                   help="text: every witness, and the traces")
    p.add_argument("--ascii", action="store_true", help="text: ASCII symbols only")
    p.set_defaults(func=cmd_diff)


def _grid(args: argparse.Namespace) -> tuple[int, int] | None:
    from baliza.main import UsageError

    if not args.grid:
        return None
    parts = args.grid.lower().split("x")
    try:
        nd, np_ = (int(x) for x in parts)
    except ValueError:
        raise UsageError(f"--grid must be NDxNP (two integers), got {args.grid!r}") from None
    if not (1 <= nd <= 1000 and 1 <= np_ <= 1000):
        raise UsageError("--grid: ND and NP must be within 1..1000")
    return nd, np_


def cmd_diff(args: argparse.Namespace) -> int:
    from baliza.commands import _options as opt
    from baliza.commands.sweep import parse_range
    from baliza.main import UsageError

    opt.integer("depth", args.depth, lo=1, hi=200)
    opt.number("timeout", args.timeout, positive=True, hi=86400.0)
    opt.integer("rlimit", args.rlimit, lo=0, hi=2**32 - 1)
    opt.output_file("output", args.output)
    opt.plot_file("plot", args.plot)
    d_range = parse_range(args.d, "d") if args.d else None
    p_range = parse_range(args.p, "p") if args.p else None
    grid = _grid(args)
    if not args.closed_loop and (args.plot or args.d or args.p or args.grid):
        raise UsageError("--plot, --d, --p and --grid need --closed-loop")
    if grid and (d_range or p_range):
        raise UsageError("--grid and --d/--p exclude each other")
    if d_range and p_range and d_range[2] * p_range[2] > 100_000:
        raise UsageError("--d x --p: at most 100,000 cells")

    from baliza.verify.diff import diff_tables, load_side
    from baliza.verify.diff.closedloop import default_grid
    from baliza.verify.diff.render import render
    from baliza.verify.solver.options import Options
    from baliza.verify.sweep.grid import linspace

    old = load_side(args.old)
    new = load_side(args.new)
    if args.odometer and not all(args.odometer in {i.name for i in s.table.inputs}
                                 for s in (old, new)):
        raise UsageError(f"--odometer: no input named '{args.odometer}' in both tables")
    opts = Options(depth=args.depth, timeout=args.timeout, rlimit=args.rlimit,
                   missing=not args.no_missing, max_step=args.max_step, odometer=args.odometer)
    cl = None
    if args.closed_loop:
        nd, np_ = grid or (12, 40)
        ds, ps = default_grid(old.table, new.table, nd, np_)
        if d_range:
            ds = linspace(*d_range)
        if p_range:
            ps = linspace(*p_range)
        cl = (ds, ps)
    report = diff_tables(old, new, opts, verdicts=not args.no_verdicts, closed_loop=cl,
                         plot=args.plot, strict=args.strict)
    ascii_only = args.ascii
    if args.format == "text" and not args.output:
        enc = getattr(sys.stdout, "encoding", None) or "ascii"
        try:
            "✓✗→".encode(enc)
        except (UnicodeEncodeError, LookupError):
            ascii_only = True
    text = render(report, args.format, verbose=args.verbose, ascii_only=ascii_only,
                  old_path=old.path if old.revision else None)
    opt.write_report(text, args.output)
    return report.exit_code
