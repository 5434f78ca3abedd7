"""Resource consumption of every z3 query of ``baliza verify`` (calibrates ``--rlimit``).

Usage: ``python benchmarks/bench_rlimit.py [TABLE ...]`` (default: the shipped
tables and the seeded defects). Wraps ``z3.Solver.check`` and reads the
``rlimit count`` statistic (cumulative per z3 context) before and after each
query (``BALIZA_RLIMIT`` / ``BALIZA_BACKSTOP`` override the budget); prints, per
table, the number of queries, the largest and total consumption, the slowest
query, and every unknown or slow (> 1 s) query with where it was asked.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import z3
from calibrate import calibration_line

ROOT = Path(__file__).resolve().parent.parent


def _count(s: z3.Solver) -> int:
    st = s.statistics()
    for k in st.keys():
        if k == "rlimit count":
            return int(st.get_key_value(k))
    return 0


_orig = z3.Solver.check
#: one probe solver per z3 context: baliza makes a context of its own per run and per
#: geometry check, and the ``rlimit count`` statistic is cumulative per context
_probes: dict[int, z3.Solver] = {}


def _context_count(ctx: z3.Context) -> int:
    probe = _probes.get(id(ctx))
    if probe is None:
        probe = _probes[id(ctx)] = z3.Solver(ctx=ctx)
    _orig(probe)
    return _count(probe)


RECORD: list[tuple[int, float, str, str]] = []
RLIMIT = int(os.environ.get("BALIZA_RLIMIT", "0")) or None
BACKSTOP = float(os.environ.get("BALIZA_BACKSTOP", "0")) or None


def _check(self: z3.Solver, *args: Any) -> z3.CheckSatResult:
    before = _context_count(self.ctx)
    t0 = time.perf_counter()
    r = _orig(self, *args)
    dt = time.perf_counter() - t0
    where = " < ".join(f"{Path(f.filename).stem}:{f.lineno}" for f in traceback.extract_stack()
                       if "/verify/" in f.filename)
    RECORD.append((_context_count(self.ctx) - before, dt,
                   "" if r != z3.unknown else self.reason_unknown(), where))
    return r


def main() -> int:
    from baliza.rules import load
    from baliza.verify.checks import run_checks
    from baliza.verify.solver.options import Options

    print(calibration_line())
    kw: dict[str, Any] = {}
    if RLIMIT:
        kw["rlimit"] = RLIMIT
    if BACKSTOP:
        kw["timeout"] = BACKSTOP

    tables = sys.argv[1:] or [str(p) for p in sorted((ROOT / "rules" / "tables").glob("*.yaml"))
                              ] + [str(p) for p in sorted((ROOT / "tests" / "data" /
                                                              "defects").glob("*.yaml"))]
    z3.Solver.check = _check  # type: ignore[method-assign]
    worst = 0
    for t in tables:
        RECORD.clear()
        t0 = time.perf_counter()
        run_checks(load(t), Options(**kw), geometry=True)
        wall = time.perf_counter() - t0
        mx = max(RECORD, default=(0, 0.0, "", ""))
        slow = max(RECORD, key=lambda r: r[1], default=(0, 0.0, "", ""))
        unk = [r for r in RECORD if r[2]]
        worst = max([worst] + [r[0] for r in RECORD if not r[2]])
        print(f"{Path(t).name:28s} queries {len(RECORD):4d}  max {mx[0] / 1e6:7.3f}M  "
              f"total {sum(r[0] for r in RECORD) / 1e6:8.2f}M  slowest {slow[1]:6.2f}s "
              f"({slow[0] / 1e6:.2f}M)  wall {wall:6.2f}s  unknown {len(unk)}"
              + (f" {sorted({r[2] for r in unk})}" if unk else ""))
        for r in RECORD:
            if r[2] or r[1] > 1.0:
                print(f"    {r[2] or 'answered'} after {r[0] / 1e6:.2f}M in {r[1]:.2f}s "
                      f"at {r[3]}")
    print(f"largest consumption of an answered query: "
          f"{worst / 1e6:.3f}M")
    return 0


if __name__ == "__main__":
    sys.exit(main())
