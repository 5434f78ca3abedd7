"""``baliza manual COMMANDS.csv``: the paper's manual mode, replayed from a command file."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from baliza.commands._closedloop import (
    EXIT_INVALID,
    add_world_options,
    build_world,
    check_numbers,
    fault_epilog,
    run_and_report,
)


def add_parser(sub: Any) -> None:
    from baliza.sim.manual import COMMAND_FILE_FORMAT

    p = sub.add_parser(
        "manual",
        help="replay a (time, speed, steer) command file through the simulator",
        description="The paper's manual mode: the rows of COMMANDS.csv drive the vehicle in "
        "the\nsimulator (paper layout or --scenario). Exit 0 whatever the outcome; 2 on\n"
        "invalid input (every bad row is listed).\n\n" + COMMAND_FILE_FORMAT,
        epilog=fault_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("commands", metavar="COMMANDS.csv",
                   help="command file (format above)")
    add_world_options(p)
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.set_defaults(func=cmd_manual)


def cmd_manual(args: argparse.Namespace) -> int:
    from baliza.sim import ScenarioError, ScriptedController, load_commands
    from baliza.sim.errors import ScenarioErrors

    check_numbers(args)
    try:
        built = build_world(args, None)
    except ScenarioError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_INVALID
    try:
        # the limits are the moving vehicle's: the scenario's, else the simulator's
        rows = load_commands(args.commands, vehicle=built[0].vehicle)
    except ScenarioErrors as exc:
        for e in exc.errors:
            print(f"{e}", file=sys.stderr)
        print(f"baliza manual: error: {args.commands}: {len(exc.errors)} problem"
              f"{'s' if len(exc.errors) != 1 else ''}; nothing was run", file=sys.stderr)
        return EXIT_INVALID
    except ScenarioError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_INVALID
    return run_and_report(args, ScriptedController(rows), None, prebuilt=built)
