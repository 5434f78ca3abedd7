"""The rule language: the table format, the expression language and the loader."""

from .errors import Loc, RuleError, RuleErrors
from .loader import bundled_tables, collect_errors, load, load_text
from .model import Table

__all__ = ["Loc", "RuleError", "RuleErrors", "Table", "bundled_tables", "collect_errors",
           "load", "load_text"]
