"""``baliza search``: look for a closed-loop counterexample to a table's properties.

Exit codes: 0 no counterexample within the budget (the output says how much
was searched: simulations, seconds, the space), 1 a counterexample (with the
``baliza sim`` command that replays it), 2 invalid input.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

EXIT_OK, EXIT_VIOLATED, EXIT_INVALID = 0, 1, 2

DEFAULT_BUDGET = 100


def add_parser(sub: Any) -> None:
    """Register the ``search`` sub-command."""
    from baliza.commands._closedloop import fault_epilog, wrapped
    from baliza.sim.faults import describe_search_faults
    from baliza.verify.closedloop.properties import PROPERTIES
    from baliza.verify.closedloop.search import METHODS
    from baliza.verify.closedloop.space import FAULT_MENU, FLOAT_DIMS, PRESETS

    p = sub.add_parser(
        "search",
        help="search the closed loop for a counterexample to the table's properties",
        description=wrapped(
            "Run RULES in the simulator over a space of scenarios (d, p, start pose, kerb, "
            "parked-car misalignment, noise, sensor faults) looking for a collision, an "
            "accepted maneuver that misses the table's acceptance criteria, a refusal of a "
            "feasible gap, a controller error or a timeout. Deterministic for a given --seed. "
            "Exit 1 with a counterexample (and the 'baliza sim' command replaying it), 0 when "
            "none was found within the budget or the time limit, 2 on invalid input."),
        epilog="\n".join([
            wrapped(f"properties: {', '.join(PROPERTIES)}; space presets: {', '.join(PRESETS)}; "
                    f"dimensions: {', '.join(FLOAT_DIMS)}, noise, seed, faults, max_faults, "
                    f"fault_time; the faults preset's menu: {', '.join(FAULT_MENU)}"),
            "", describe_search_faults(), "", fault_epilog()]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("rules", metavar="RULES", help="rule file or bundled table name")
    p.add_argument("--method", choices=METHODS, default="hypothesis",
                   help="hypothesis (shrinks; default), random (uniform baseline) or guided "
                   "(differential evolution on the robustness)")
    p.add_argument("--budget", type=int, default=None, metavar="N",
                   help=f"simulations of the search phase (default {DEFAULT_BUDGET}, or "
                   "unlimited with --time)")
    p.add_argument("--time", type=float, default=None, metavar="S",
                   help="wall-time limit in seconds, shrinking included; it holds inside a "
                   "simulation too: one still running at the limit is stopped, not judged, "
                   "and the search ends 'stopped by the time limit'")
    p.add_argument("--shrink-budget", type=int, default=100, metavar="N",
                   help="simulations spent shrinking a counterexample (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument("--space", metavar="FILE|PRESET", default="paper",
                   help="space file (YAML or JSON) or preset name (default: paper)")
    p.add_argument("--range", action="append", default=[], metavar="NAME=LO,HI",
                   help="override one dimension, e.g. 'p=600,960', 'start_heading=-1 deg,"
                   "1 deg', 'noise=both', 'faults=dropout,heading:bias' (repeatable)")
    p.add_argument("--property", action="extend", nargs="+", default=None, metavar="NAME",
                   help="only these properties (default: all)")
    p.add_argument("--refusal-margin", type=float, default=None, metavar="MM",
                   help="margin of refusal-sound [mm] (default: the table's s + 30 mm)")
    p.add_argument("--db", metavar="DIR", default=None,
                   help="Hypothesis example database directory (default: none)")
    p.add_argument("--dt", type=float, default=0.02, help="simulator step [s] (default 0.02)")
    p.add_argument("--t-max", type=float, default=120.0, help="time limit of a run [s]")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="FILE", help="trajectory figure of the counterexample")
    p.set_defaults(func=cmd_search)


def _space(args: argparse.Namespace, table: Any) -> Any:
    from pathlib import Path

    from baliza.verify.closedloop.space import PRESETS, load_space, parse_range_option, preset_space

    if args.space in PRESETS and not Path(args.space).exists():
        space = preset_space(args.space, table)
    else:
        space = load_space(args.space, table)
    overrides: dict[str, Any] = {}
    for item in args.range:
        key, value = parse_range_option(item)
        if key in overrides:
            raise ValueError(f"--range {key} given twice")
        overrides[key] = value
    if overrides:
        space = space.with_ranges(overrides, table, "--range")
    return space


def cmd_search(args: argparse.Namespace) -> int:
    """Run the search; print the summary or JSON; return the exit code."""
    from baliza.commands import _options as opt
    from baliza.main import UsageError
    from baliza.rules import load
    from baliza.verify.closedloop.properties import PROPERTIES
    from baliza.verify.closedloop.search import (
        counterexample_report,
        format_result,
        plot_counterexample,
        search,
    )
    from baliza.verify.closedloop.space import SpaceError

    opt.number("time", args.time, positive=True, hi=7 * 86400.0)
    opt.number("refusal_margin", args.refusal_margin, positive=True, hi=10_000.0)
    opt.time_step(args.dt, args.t_max)
    opt.integer("budget", args.budget, lo=1, hi=10_000_000)
    opt.integer("shrink_budget", args.shrink_budget, lo=0, hi=10_000_000)
    opt.integer("seed", args.seed, lo=0, hi=2**63 - 1)
    props = tuple(dict.fromkeys(args.property)) if args.property else PROPERTIES
    bad = [q for q in props if q not in PROPERTIES]
    if bad:
        raise UsageError(f"unknown property {bad[0]!r}; one of {', '.join(PROPERTIES)}")
    opt.plot_file("plot", args.plot)
    budget = args.budget if args.budget is not None else (None if args.time else DEFAULT_BUDGET)

    table = load(args.rules)
    try:
        space = _space(args, table)
    except (SpaceError, ValueError) as exc:
        print(f"baliza search: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        result = search(table, args.rules, space, method=args.method, properties=props,
                        budget=budget, time_s=args.time, seed=args.seed, db=args.db,
                        shrink_budget=args.shrink_budget, refusal_margin=args.refusal_margin,
                        dt=args.dt, t_max=args.t_max)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cex = result.counterexample
    if cex is not None and args.plot:
        try:
            plot_counterexample(table, cex, args.plot)
        except (ImportError, ValueError, OSError) as exc:
            print(f"baliza search: cannot draw {args.plot}: {exc}", file=sys.stderr)
    if args.json:
        data = result.to_json()
        if cex is not None:
            data["counterexample"]["report"] = counterexample_report(table, cex)
            if args.plot:
                data["counterexample"]["plot"] = args.plot
        print(json.dumps(data, indent=2, default=str))
    else:
        print(format_result(result, table))
    return EXIT_VIOLATED if cex is not None else EXIT_OK
