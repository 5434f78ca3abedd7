"""What ``baliza check``, ``verify`` and ``report`` share: the solver options and the run.

Exit codes: 0 all proved, 1 a violated error, 2 invalid input, 3 inconclusive.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any

from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_RLIMIT

if TYPE_CHECKING:  # the command line starts without loading z3
    from baliza.rules.model import Table
    from baliza.verify.solver.options import Options


def add_solver_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=("text", "json", "sarif", "junit"), default="text",
                   help="report format")
    add_query_options(p)
    p.add_argument("--output", "-o", metavar="FILE", help="write the report to FILE")
    add_assumption_options(p)
    p.add_argument("--verbose", "-v", action="store_true",
                   help="text: show every result and every witness")
    p.add_argument("--ascii", action="store_true", help="text: ASCII symbols only")


def add_query_options(p: argparse.ArgumentParser) -> None:
    """The bounds and budgets of the z3 queries (``check``, ``verify``, ``report``)."""
    p.add_argument("--depth", type=int, default=10, metavar="K",
                   help="bound of the bounded model checking, in ticks (default 10)")
    p.add_argument("--induction", type=int, default=3, metavar="K",
                   help="largest k tried for k-induction (default 3)")
    p.add_argument("--rlimit", type=int, default=DEFAULT_RLIMIT, metavar="N",
                   help="budget of one solver query in z3 resource units: deterministic, "
                   f"the same verdicts under any machine load (default {DEFAULT_RLIMIT:,}; "
                   "0 = unlimited)")
    p.add_argument("--timeout", type=float, default=DEFAULT_BACKSTOP, metavar="S",
                   help="wall-clock backstop of one solver query in seconds; an answer cut "
                   f"by it is unknown and machine-dependent (default {DEFAULT_BACKSTOP:g})")


def add_assumption_options(p: argparse.ArgumentParser) -> None:
    """The modelling assumptions and ``--strict`` (``check``, ``verify``, ``report``)."""
    p.add_argument("--max-step", action=argparse.BooleanOptionalAction, default=True,
                   help="assume every input changes by at most its declared max_step per "
                   "tick, also across missing readings (default: on; --no-max-step "
                   "allows any jump)")
    p.add_argument("--odometer", metavar="INPUT",
                   help="assume INPUT moves with the sign of the commanded speed")
    p.add_argument("--no-missing", action="store_true",
                   help="do not model missing readings (shorter witnesses, fewer behaviours)")
    p.add_argument("--strict", action="store_true",
                   help="warnings fail the run like errors (a violated warning exits 1, an "
                   "unknown one 3); default: only errors decide the exit code")


def checked_options(args: argparse.Namespace,
                    seed_flag: str = "search_seed") -> tuple[Table, Options]:
    """Check the solver and search options of ``args``, load the table and build the
    solver :class:`~baliza.verify.solver.options.Options`: ``(table, options)``.

    ``seed_flag`` names the option of the search seed in messages (``baliza report``
    calls it ``--seed``). Raises ``UsageError`` (exit 2) for a bad value,
    ``RuleErrors`` for a bad table."""
    from baliza.commands import _options as opt
    from baliza.main import UsageError
    from baliza.rules import load
    from baliza.verify.solver.options import Options

    opt.integer("depth", args.depth, lo=1, hi=200)
    opt.number("timeout", args.timeout, positive=True, hi=86400.0)
    opt.integer("rlimit", args.rlimit, lo=0, hi=2**32 - 1)
    opt.integer("induction", args.induction, lo=1, hi=50)
    opt.integer("search_budget", args.search_budget, lo=0, hi=100_000)
    opt.integer("certify_cells", getattr(args, "certify_cells", 0), lo=0, hi=1000)
    opt.integer(seed_flag, args.search_seed, lo=0, hi=2**63 - 1)
    opt.output_file("output", args.output)
    table = load(args.rules)
    if args.odometer and args.odometer not in {i.name for i in table.inputs}:
        raise UsageError(f"--odometer: no input named '{args.odometer}'")
    opts = Options(depth=args.depth, induction=args.induction, timeout=args.timeout,
                   rlimit=args.rlimit,
                   missing=not args.no_missing, max_step=args.max_step,
                   odometer=args.odometer)
    return table, opts


def run_checks_command(args: argparse.Namespace) -> int:
    from baliza.commands import _options as opt
    from baliza.verify.checks import run_checks
    from baliza.verify.progress import Progress, showing
    from baliza.verify.report import render

    table, opts = checked_options(args)
    with showing(Progress(sys.stderr)):
        report = run_checks(table, opts, geometry=args.geometry,
                            closed_loop=args.geometry and args.search_budget > 0,
                            rules=args.rules, search_budget=args.search_budget,
                            search_seed=args.search_seed, strict=args.strict,
                            certify_cells=getattr(args, "certify_cells", 0)
                            if args.geometry else 0)
    kw: dict[str, Any] = {}
    if args.format == "text":
        enc = getattr(sys.stdout, "encoding", None) or "ascii"
        try:
            "✓✗→—".encode(enc)
            ascii_only = args.ascii
        except (UnicodeEncodeError, LookupError):
            ascii_only = True
        kw = {"verbose": args.verbose, "ascii_only": ascii_only or bool(args.output and
                                                                       args.ascii)}
    text = render(report, args.format, **kw)
    opt.write_report(text, args.output)
    return report.exit_code
