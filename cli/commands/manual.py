"""``baliza manual COMMANDS.csv``: the paper's manual mode, replayed from a command file."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from baliza.commands._closedloop import (
    EXIT_INVALID,
    add_world_options,
    check_numbers,
    run_and_report,
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "manual",
        help="replay a (time, speed, steer) command file through the simulator",
        description="The paper's manual mode: CSV rows 'time_s,speed_mm_s,steer_rad' "
        "(steer may be written '10 deg') drive the vehicle; the last command holds.",
    )
    p.add_argument("commands", metavar="COMMANDS.csv")
    add_world_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_manual)


def cmd_manual(args: argparse.Namespace) -> int:
    from baliza.sim import ScenarioError, ScriptedController, load_commands

    check_numbers(args)
    try:
        rows = load_commands(args.commands)
    except (ScenarioError, OSError, ValueError) as exc:
        print(f"{args.commands}: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return run_and_report(args, ScriptedController(rows), None)
