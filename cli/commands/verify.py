"""``baliza verify [RULES]``: every check of ``check``, the geometry, and a search.

Adds to ``baliza check`` the geometry obligations of Eq. 1 / Eq. 5
(:mod:`baliza.verify.geometry`) and a short, deterministic closed-loop
counterexample search (``--search-budget`` simulations; a counterexample is a
violated error, no counterexample an info result: a search is not a proof), and a
coarse certificate of ``--certify-cells`` cells (``baliza certify`` on a few cells: a
violated cell is an error, the proof for those cells an info result).
Exit codes: 0 all proved, 1 a violated error, 2 invalid input, 3 inconclusive.
"""

from __future__ import annotations

import argparse
from typing import Any

from baliza.commands._judging import add_solver_options, run_checks_command
from baliza.verify.budget import CERTIFY_CELLS, SEARCH_BUDGET  # no z3 import: light start-up


def add_parser(sub: Any) -> None:
    p = sub.add_parser("verify", help="every check + geometry (Eq. 1/5) + closed-loop search")
    p.add_argument("rules", metavar="RULES", nargs="?", default="paper",
                   help="rule file path or bundled table name (default: paper)")
    add_solver_options(p)
    p.add_argument("--search-budget", type=int, default=SEARCH_BUDGET, metavar="N",
                   help="simulations of the closed-loop counterexample search (hypothesis "
                   "method, space 'paper', every property; as many again shrinking a "
                   f"counterexample; default {SEARCH_BUDGET}; 0 = no search). Deterministic. "
                   "A counterexample fails the run; none found is reported as info, "
                   "never as proved")
    p.add_argument("--search-seed", type=int, default=0, metavar="SEED",
                   help="seed of that search (default 0)")
    p.add_argument("--certify-cells", type=int, default=CERTIFY_CELLS, metavar="N",
                   help="cells of 2.5 mm, spread over the (d, p) domain, that a coarse "
                   "closed-loop certificate proves for every run (every d, p of the cell, "
                   "start and scan phase; see 'baliza certify'); a violated cell fails the "
                   f"run (default {CERTIFY_CELLS}; 0 = none)")
    p.set_defaults(func=cmd_verify, geometry=True)


def cmd_verify(args: argparse.Namespace) -> int:
    return run_checks_command(args)
