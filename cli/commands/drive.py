"""``baliza drive``: the paper's manual mode, live from the keyboard (curses)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from baliza.commands._closedloop import (
    EXIT_INVALID,
    EXIT_OK,
    add_world_options,
    build_world,
    check_numbers,
    fault_epilog,
    format_outcome,
    wrapped,
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "drive",
        help="drive the simulated car from the keyboard (interactive manual mode)",
        description=wrapped(
            "The paper's manual mode, live in the terminal: arrows or w/a/s/d change speed and "
            "steering, space stops, p declares the car parked, q quits. The outcome is printed "
            "at the end like 'baliza sim'."),
        epilog=fault_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_world_options(p)
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.set_defaults(func=cmd_drive)


def cmd_drive(args: argparse.Namespace) -> int:
    from baliza.main import UsageError
    from baliza.sim import ScenarioError
    from baliza.sim.keyboard import drive_interactive

    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        raise UsageError("baliza drive needs a terminal; use 'baliza manual FILE.csv' to replay "
                         "commands")
    check_numbers(args)
    try:
        world, _, faults = build_world(args, None)
    except ScenarioError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_INVALID
    outcome = drive_interactive(world, dt=args.dt, noise=args.noise, seed=args.seed,
                                faults=faults or None)
    data = outcome.to_json()
    print(json.dumps(data, indent=2) if args.json else format_outcome(data, outcome))
    return EXIT_OK
