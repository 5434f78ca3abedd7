"""Benchmark of ``baliza search``: simulations to the first counterexample.

For each seeded-defect table of ``tests/data/search`` and each method
(hypothesis, random, guided) the search runs with several seeds on the paper's
space (d in [0.15 W, 0.40 W], p in [p_min, 2 L]) without shrinking, and the
number of simulations until the first counterexample is recorded. Printed: the
median (and the range) over the seeds, with how many seeds found one within the
budget (a miss counts as ``budget + 1`` in the median).

Run::

    .venv/bin/python benchmarks/bench_search.py [--seeds 5] [--budget 200]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from calibrate import calibration_line

ROOT = Path(__file__).resolve().parents[1]

from baliza.rules import load  # noqa: E402
from baliza.verify.closedloop.search import METHODS, search  # noqa: E402
from baliza.verify.closedloop.space import preset_space  # noqa: E402

#: (defect table, properties attacked, what it breaks)
CASES: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("corrected-no-rmin", ("no-collision",), "R >= R_min check removed"),
    ("paper-no-rmin", ("no-collision",), "R >= R_min check removed"),
    ("corrected-weak-rmin", ("no-collision",), "check weakened to R >= 0.9 R_min"),
)


def run(seeds: int, budget: int, methods: tuple[str, ...]) -> list[dict[str, object]]:
    """Run every case and method; return one row per (case, method)."""
    rows = []
    for name, props, what in CASES:
        rules = str(ROOT / "tests" / "data" / "search" / f"{name}.yaml")
        table = load(rules)
        space = preset_space("paper", table)
        for method in methods:
            counts, seconds = [], 0.0
            for seed in range(seeds):
                t0 = time.perf_counter()
                r = search(table, rules, space, method=method, properties=props,
                           budget=budget, shrink_budget=0, seed=seed)
                seconds += time.perf_counter() - t0
                counts.append(r.counterexample.found_at if r.counterexample else None)
            found = [c for c in counts if c is not None]
            med = statistics.median([c if c is not None else budget + 1 for c in counts])
            rows.append({"table": name, "defect": what, "method": method,
                         "median": med, "found": len(found), "seeds": seeds,
                         "min": min(found, default=None), "max": max(found, default=None),
                         "counts": counts, "seconds": seconds})
            print(f"  {name:<22} {method:<10} median {med:>6} sims  "
                  f"found {len(found)}/{seeds}  per seed {counts}  ({seconds:.1f} s)",
                  file=sys.stderr)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=200, help="simulations per search at most")
    ap.add_argument("--method", action="append", choices=METHODS, default=None)
    args = ap.parse_args(argv)
    methods = tuple(args.method) if args.method else METHODS
    print(calibration_line())
    rows = run(args.seeds, args.budget, methods)
    print(f"\nsimulations to the first counterexample (median over {args.seeds} seeds, "
          f"budget {args.budget}; space: paper d x p, no shrinking)\n")
    print(f"{'table':<22} {'defect':<34} {'method':<10} {'median':>7} {'found':>6} "
          f"{'range':>11}")
    for r in rows:
        rng = f"{r['min']}-{r['max']}" if r["min"] is not None else "-"
        print(f"{r['table']:<22} {r['defect']:<34} {r['method']:<10} {r['median']:>7} "
              f"{str(r['found']) + '/' + str(r['seeds']):>6} {rng:>11}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
