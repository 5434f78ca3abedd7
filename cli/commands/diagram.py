"""``baliza diagram RULES``: the machine as Mermaid or Graphviz DOT text."""

from __future__ import annotations

import argparse
from typing import Any

from baliza.rules.loader import load


def add_parser(sub: Any) -> None:
    p = sub.add_parser("diagram", help="draw the machine (guards and transition ids on the edges)")
    p.add_argument("rules", metavar="RULES")
    p.add_argument("--format", choices=("mermaid", "dot"), default="mermaid",
                   help="Mermaid or Graphviz DOT text")
    p.set_defaults(func=cmd_diagram)


def cmd_diagram(args: argparse.Namespace) -> int:
    from baliza.fsm.diagram import to_dot, to_mermaid

    table = load(args.rules)
    print(to_mermaid(table) if args.format == "mermaid" else to_dot(table))
    return 0
