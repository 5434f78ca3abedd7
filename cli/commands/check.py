"""``baliza check RULES``: prove or refute a rule table with z3.

The structural, guard, partial-operation, output-range and z3 checks
(reachability, invariants by k-induction and bounded model checking). Exit codes:
0 all proved, 1 a violated error, 2 invalid input, 3 inconclusive.
"""

from __future__ import annotations

import argparse
from typing import Any

from baliza.commands._judging import add_solver_options, run_checks_command


def add_parser(sub: Any) -> None:
    p = sub.add_parser("check", help="prove or refute a rule table (z3: structure, guards, "
                       "partial operations, reachability, invariants)")
    p.add_argument("rules", metavar="RULES", help="rule file path or bundled table name")
    add_solver_options(p)
    p.set_defaults(func=cmd_check, geometry=False, search_budget=0, search_seed=0)


def cmd_check(args: argparse.Namespace) -> int:
    return run_checks_command(args)
