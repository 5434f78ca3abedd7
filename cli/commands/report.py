"""``baliza report RULES -o FILE.html``: the review report, one self-contained HTML file.

Runs what ``baliza verify`` runs (the same options, verdict and exit code) and
writes the verdict, the traceability matrix (paper step -> states and
transitions -> results), the table with badges on its lines, every result with
its witness, figures and replay command, the state diagram, the (d, p) map of a
coarse sweep with the verifier's boundary, the certified map of ``--certify
CERT.json`` (written by ``baliza certify --json``), the coverage of the simulations
and the commands that reproduce everything (:mod:`baliza.verify.review`).
Exit codes: those of ``baliza verify`` -- 0 all proved, 1 a violated error,
2 invalid input (also a ``--certify`` file that is not a certificate of the table),
3 inconclusive, 4 internal error.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from baliza.commands._judging import add_assumption_options, add_query_options
from baliza.verify.budget import CERTIFY_CELLS, SEARCH_BUDGET  # no z3 import: light start-up

#: default cells of the coarse sweep, along d and along p
SWEEP_CELLS = "8:16"


def add_parser(sub: Any) -> None:
    p = sub.add_parser("report", help="the review report: verify's verdict, traceability, "
                       "witnesses, figures and coverage in one self-contained HTML file")
    p.add_argument("rules", metavar="RULES", help="rule file path or bundled table name")
    p.add_argument("--output", "-o", metavar="FILE.html", required=True,
                   help="the HTML file to write")
    add_query_options(p)
    add_assumption_options(p)
    p.add_argument("--search-budget", type=int, default=SEARCH_BUDGET, metavar="N",
                   help="simulations of the closed-loop counterexample search, as for "
                   f"'baliza verify' (default {SEARCH_BUDGET}; 0 = no search)")
    p.add_argument("--seed", type=int, default=0, metavar="N", dest="search_seed",
                   help="seed of that search, as 'baliza verify --search-seed' (default 0)")
    p.add_argument("--sweep-cells", default=SWEEP_CELLS, metavar="ND:NP",
                   help="cells of the coarse (d, p) sweep along d and p, over the ranges of "
                   f"'baliza sweep' (default {SWEEP_CELLS}; 0 = no sweep)")
    p.add_argument("--certify-cells", type=int, default=CERTIFY_CELLS, metavar="N",
                   help="cells of the coarse closed-loop certificate, as for 'baliza verify' "
                   f"(default {CERTIFY_CELLS}; 0 = none)")
    p.add_argument("--certify", metavar="CERT.json",
                   help="include a certificate written by 'baliza certify RULES --json' (of "
                   "the same table) as a map")
    p.set_defaults(func=cmd_report)


def _sweep_cells(text: str) -> tuple[int, int] | None:
    from baliza.main import UsageError

    if text.strip() == "0":
        return None
    parts = text.split(":")
    try:
        nd, np_ = (int(x) for x in parts)
    except ValueError:
        raise UsageError(f"--sweep-cells: must be ND:NP (two integers) or 0, got {text!r}"
                         ) from None
    if not (1 <= nd <= 200 and 1 <= np_ <= 400):
        raise UsageError(f"--sweep-cells: need 1 <= ND <= 200 and 1 <= NP <= 400, got {text!r}")
    return nd, np_


def _certificate(path: str, table: Any) -> Any:
    """The certificate in ``path`` (``baliza certify --json``), checked to be of ``table``."""
    import json

    from baliza.main import UsageError
    from baliza.verify.certify.cells import CertifyResult

    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise UsageError(f"--certify: cannot read {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise UsageError(f"--certify: {path} is not JSON: {exc}") from None
    try:
        cert = CertifyResult.from_json(data)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise UsageError(f"--certify: {path} is not the JSON of 'baliza certify --json' "
                         f"({type(exc).__name__}: {exc})") from None
    if cert.table_id != table.id:
        raise UsageError(f"--certify: {path} certifies table '{cert.table_id}', not "
                         f"'{table.id}'")
    return cert


def cmd_report(args: argparse.Namespace) -> int:
    from baliza.commands._judging import checked_options
    from baliza.main import UsageError

    if not str(args.output).lower().endswith((".html", ".htm")):
        raise UsageError(f"--output: {args.output} must end in .html")
    cells = _sweep_cells(args.sweep_cells)
    table, opts = checked_options(args, seed_flag="seed")
    certificate = _certificate(args.certify, table) if args.certify else None
    from baliza.verify.review import build_review, write_html

    command = ["baliza", *getattr(args, "argv", sys.argv[1:])]
    review = build_review(table, args.rules, opts, search_budget=args.search_budget,
                          search_seed=args.search_seed, strict=args.strict, sweep_cells=cells,
                          argv=command, output=args.output, certify_cells=args.certify_cells,
                          certificate=certificate)
    try:
        write_html(review, args.output)
    except OSError as exc:
        raise UsageError(f"cannot write {args.output}: {exc}") from None
    print(f"baliza report: wrote {args.output} ({review.seconds:.1f} s) -- verdict: "
          f"{review.report.verdict.value.upper()} (exit {review.exit_code})")
    return review.exit_code
