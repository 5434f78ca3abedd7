"""The rule language: the table format, the expression language and the loader."""

from baliza.rules.errors import Loc, RuleError, RuleErrors
from baliza.rules.loader import bundled_tables, collect_errors, load, load_text
from baliza.rules.model import Table

__all__ = ["Loc", "RuleError", "RuleErrors", "Table", "bundled_tables", "collect_errors",
           "load", "load_text"]
