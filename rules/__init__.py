"""The rule language: the table format, the expression language and the loader.

Owns reading a table file in stages (:mod:`.loader`: text, strict YAML 1.2
(:mod:`.yamlnode`), JSON Schema (:mod:`.schema`), the frozen model
(:mod:`.build`, :mod:`.model`), semantic checks), the expression language parsed
once (:mod:`.expr`) and its float and numpy evaluators (:mod:`.evaluate`), the
error family (:mod:`.errors`), the bundled tables and the mutation generator
(:mod:`.mutate`). Imports nothing else of baliza: every other package reads tables
through this one, never raw YAML.
"""

from baliza.rules.errors import Loc, RuleError, RuleErrors
from baliza.rules.loader import bundled_tables, collect_errors, load, load_text
from baliza.rules.model import Table

__all__ = ["Loc", "RuleError", "RuleErrors", "Table", "bundled_tables", "collect_errors",
           "load", "load_text"]
