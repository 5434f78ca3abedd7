"""Every command on the whole mutation corpus: exit codes, internal errors, time.

The corpus is :mod:`baliza.rules.mutate` applied to every bundled table
(``--per-table`` mutants each, ``--seed``); the test suite runs a seeded sample of
it (``tests/test_mutation_corpus.py``). Prints, per command, how many mutants
ended with each exit code and how long the command took per mutant, and lists
every internal error (exit 4) or exit 2 without a ``FILE:LINE:COL`` line. Exit 1
when there is any.

Usage: ``python benchmarks/bench_mutants.py [--per-table 100] [--seed 1]
[--commands validate,check,sim,verify,sweep,search,certify]``
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import re
import sys
import tempfile
import time
from pathlib import Path

from calibrate import calibration_line

from baliza.main import main as baliza
from baliza.rules import bundled_tables
from baliza.rules.mutate import mutants

LOCATED = re.compile(r"^(.+):(\d+):(\d+): error: ")
COMMANDS = {
    "validate": [],
    "diagram": [],
    "check": ["--format", "json", "--rlimit", "300000", "--depth", "4", "--induction", "1",
              "--timeout", "10"],
    "sim": ["--d", "65", "--p", "900", "--t-max", "60", "--json"],
    "verify": ["--search-budget", "2", "--rlimit", "300000", "--depth", "4", "--induction", "1",
               "--timeout", "10", "--format", "json"],
    "sweep": ["--d", "45:90:2", "--p", "800:900:2", "--workers", "1", "--quiet", "--t-max", "60"],
    "search": ["--budget", "3", "--shrink-budget", "0", "--t-max", "60", "--json"],
    "certify": ["--d", "60:62.5", "--p", "900:902.5", "--workers", "1", "--json"],
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-table", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--commands", default=",".join(COMMANDS))
    args = ap.parse_args()
    print(calibration_line())
    bad: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for name, path in bundled_tables().items():
            text = Path(path).read_text(encoding="utf-8")
            for i, m in enumerate(mutants(text, args.per_table, seed=args.seed)):
                f = Path(tmp) / f"{name}-{i:03d}-{m.operator}.yaml"
                f.write_text(m.text, encoding="utf-8")
                files.append(f)
        print(f"{len(files)} mutants of {len(bundled_tables())} tables (seed {args.seed})")
        for cmd in args.commands.split(","):
            codes: collections.Counter[int] = collections.Counter()
            t0 = time.perf_counter()
            for f in files:
                out, err = io.StringIO(), io.StringIO()
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                    code = baliza([cmd, str(f), *COMMANDS[cmd]])
                codes[code] += 1
                text = err.getvalue()
                if code == 4 or "Traceback" in text:
                    bad.append(f"{cmd} {f.name}: exit {code}: {text.strip()[:300]}")
                elif code == 2 and not all(LOCATED.match(ln) or ln.startswith(f"baliza {cmd}")
                                           for ln in text.splitlines() if ln.strip()):
                    bad.append(f"{cmd} {f.name}: exit 2 without FILE:LINE:COL: {text[:300]}")
            dt = time.perf_counter() - t0
            shown = ", ".join(f"exit {k}: {v}" for k, v in sorted(codes.items()))
            print(f"{cmd:9s} {shown:50s} {dt / len(files) * 1e3:8.1f} ms per mutant")
    for line in bad:
        print("BAD", line)
    print(f"{len(bad)} internal errors or unlocated invalid-input reports")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
