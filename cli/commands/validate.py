"""``baliza validate RULES...``: load and validate rule tables (fast; for editors and hooks).

Exit 0 when every table loads, 2 otherwise; every problem is printed as
``FILE:LINE:COL: error: path: message``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from baliza.rules.loader import collect_errors


def add_parser(sub: Any) -> None:
    p = sub.add_parser("validate",
                       help="load and validate rule tables (fast; for editors and hooks)")
    p.add_argument("rules", nargs="+", metavar="RULES",
                   help="rule file paths or bundled table names")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing for valid tables")
    p.set_defaults(func=cmd_validate)


def cmd_validate(args: argparse.Namespace) -> int:
    failed = False
    for source in args.rules:
        errors = collect_errors(source)
        for e in errors:
            print(str(e), file=sys.stderr)
        if errors:
            failed = True
        elif not args.quiet:
            print(f"{source}: ok")
    return 2 if failed else 0
