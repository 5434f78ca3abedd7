"""``baliza validate``, ``baliza schema``, ``baliza tables`` and ``baliza diagram``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from baliza.rules.loader import bundled_tables, collect_errors, load
from baliza.rules.schema import table_schema


def add_parser(sub: Any) -> None:
    p = sub.add_parser("validate",
                       help="load and validate rule tables (fast; for editors and hooks)")
    p.add_argument("rules", nargs="+", metavar="RULES",
                   help="rule file paths or bundled table names")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing for valid tables")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("schema", help="print the JSON Schema of the rule-table format")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("tables", help="list the bundled tables")
    p.set_defaults(func=cmd_tables)

    p = sub.add_parser("diagram", help="draw the machine (guards and transition ids on the edges)")
    p.add_argument("rules", metavar="RULES")
    p.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    p.set_defaults(func=cmd_diagram)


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


def cmd_schema(args: argparse.Namespace) -> int:
    print(json.dumps(table_schema(), indent=2))
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    for name, path in bundled_tables().items():
        table = load(name)
        counts = f"{len(table.states)} states, {len(table.transitions)} transitions"
        print(f"{name:20s} {counts}  {path}")
    return 0


def cmd_diagram(args: argparse.Namespace) -> int:
    from baliza.fsm.diagram import to_dot, to_mermaid

    table = load(args.rules)
    print(to_mermaid(table) if args.format == "mermaid" else to_dot(table))
    return 0
