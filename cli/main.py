"""The ``baliza`` command line.

Exit codes (documented in the README):

0  success: valid / all proved / nothing found
1  a property is violated (a counterexample or witness was found)
2  invalid input (bad rule file, bad option)
3  inconclusive (some result is unknown: solver timeout, abstraction)
4  internal error: baliza itself failed (a bug to report, never a verdict on the table)

Each sub-command lives in its own module exposing ``add_parser(subparsers)``;
heavy imports (z3, matplotlib, shapely) happen inside the command functions so
``baliza validate`` stays fast enough for an editor or a pre-commit hook.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from typing import TextIO

from baliza.rules.errors import RuleError, RuleErrors

EXIT_OK = 0
EXIT_VIOLATED = 1
EXIT_INVALID = 2
EXIT_UNKNOWN = 3
EXIT_INTERNAL = 4

#: modules that contribute sub-commands, in help order
COMMAND_MODULES: tuple[str, ...] = tuple(f"baliza.commands.{name}" for name in (
    "validate", "schema", "tables", "diagram",
    "check", "verify", "report", "diff",
    "sim", "manual", "drive",
    "search", "sweep", "certify",
))


class UsageError(Exception):
    """A bad command-line value; reported like a rule error with exit code 2."""


def report_errors(errors: Sequence[RuleError], stream: TextIO | None = None) -> None:
    """Print ``FILE:LINE:COL: error: message`` lines to stderr, one per problem."""
    out = stream if stream is not None else sys.stderr
    for e in errors:
        print(str(e), file=out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="baliza",
        description="Formal rule engine and verification suite for rule-based parking "
        "controllers.",
        epilog="exit codes: 0 ok/proved, 1 violated, 2 invalid input, 3 inconclusive, "
        "4 internal error",
    )
    parser.add_argument("--debug", action="store_true",
                        help="print the Python traceback of an internal error (exit 4)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(name)
        module.add_parser(sub)
    for command in sub.choices.values():
        _say_defaults(command)
    return parser


def _say_defaults(parser: argparse.ArgumentParser) -> None:
    """Every option's help ends with its default, unless it states one already."""
    for action in parser._actions:
        if not action.option_strings or action.help in (None, argparse.SUPPRESS):
            continue
        if action.nargs == 0 or "default" in (action.help or ""):
            continue  # flags; helps that say their default in their own words
        d = action.default
        shown = "none" if d is None or d == [] else str(d)
        action.help = f"{action.help} (default: {shown})" if action.help else \
            f"(default: {shown})"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``baliza`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 on --help
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_INVALID
    #: the command line as given (``baliza report`` prints it in its header)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    try:
        return int(args.func(args))
    except RuleErrors as exc:
        report_errors(exc.errors)
        return EXIT_INVALID
    except RuleError as exc:
        report_errors([exc])
        return EXIT_INVALID
    except UsageError as exc:
        print(f"baliza {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except BrokenPipeError:
        return EXIT_OK
    except KeyboardInterrupt:
        print(f"baliza {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a crash of baliza is never a verdict on the table
        return internal_error(args.command, exc, debug=args.debug)


def internal_error(command: str | None, exc: BaseException, debug: bool = False) -> int:
    """Report a failure of baliza itself on one line (the traceback with ``--debug``)
    and return :data:`EXIT_INTERNAL`.

    CI reads exit 1 as "the table is wrong": a crash must never look like that.
    """
    import os
    import traceback

    where = ""
    tb = traceback.extract_tb(exc.__traceback__)
    if tb:
        last = tb[-1]
        where = f" at {os.path.basename(last.filename)}:{last.lineno}"
    print(f"baliza {command or ''}: internal error: {type(exc).__name__}: {exc}{where} "
          "(a bug in baliza, not a verdict on the table; run with --debug for the traceback)",
          file=sys.stderr)
    if debug:
        traceback.print_exception(exc, file=sys.stderr)
    return EXIT_INTERNAL


def dump_json(data: object) -> None:
    """Print ``data`` as indented JSON on stdout."""
    print(json.dumps(data, indent=2, sort_keys=False, default=str))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
