"""``baliza tables``: list the bundled tables with their sizes and files."""

from __future__ import annotations

import argparse
from typing import Any

from baliza.rules.loader import bundled_tables, load


def add_parser(sub: Any) -> None:
    p = sub.add_parser("tables", help="list the bundled tables")
    p.set_defaults(func=cmd_tables)


def cmd_tables(args: argparse.Namespace) -> int:
    for name, path in bundled_tables().items():
        table = load(name)
        counts = f"{len(table.states)} states, {len(table.transitions)} transitions"
        print(f"{name:20s} {counts}  {path}")
    return 0
