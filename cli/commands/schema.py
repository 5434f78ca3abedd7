"""``baliza schema``: print the JSON Schema of the rule-table format (for editors)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from baliza.rules.schema import table_schema


def add_parser(sub: Any) -> None:
    p = sub.add_parser("schema", help="print the JSON Schema of the rule-table format")
    p.set_defaults(func=cmd_schema)


def cmd_schema(args: argparse.Namespace) -> int:
    print(json.dumps(table_schema(), indent=2))
    return 0
