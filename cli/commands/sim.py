"""``baliza sim RULES``: run a rule table by the reference engine in the closed-loop simulator."""

from __future__ import annotations

import argparse
from typing import Any

from baliza.commands._closedloop import (
    add_world_options,
    check_numbers,
    fault_epilog,
    run_and_report,
    wrapped,
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sim",
        help="run a rule table in the closed-loop simulator",
        description=wrapped(
            "Run RULES by the reference engine in the simulator on the paper layout (d, p) or "
            "a scenario file. Exit 0 whatever the outcome; 2 on invalid input."),
        epilog=fault_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("rules", metavar="RULES", help="rule file or bundled table name")
    add_world_options(p)
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.set_defaults(func=cmd_sim)


def cmd_sim(args: argparse.Namespace) -> int:
    from baliza.fsm.engine import TableController
    from baliza.rules import load

    check_numbers(args)
    table = load(args.rules)
    return run_and_report(args, TableController(table), table)
