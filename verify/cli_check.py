"""``baliza check``: being written; registers nothing yet."""

from typing import Any


def add_parser(sub: Any) -> None:
    return None
