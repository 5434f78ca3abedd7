"""``baliza check`` on single edits of a table against the table itself, as ratios.

A seeded set of single edits (:mod:`baliza.rules.mutate`) of each ``--table``
(default ``paper``); edits the loader rejects (a ``RuleError``: an invalid edit)
are counted and skipped. Every check runs in-process, as ``baliza check`` runs
it (:func:`baliza.verify.checks.run_checks` with the command's default options;
loading the text included), and the timings alternate: table, edit, table,
edit, ..., table. An edit's ratio is its time over the mean of the two table runs
around it, so that drift of the machine load cancels; the median of all table
runs is printed beside the calibration line.

Printed: the slowest edits with their ratio, exit code and description, then the
median and maximum ratio against the targets (median <= 1.5, max <= 3). Wall and
CPU time are both measured; the targets are on wall time. Exit 0 (a benchmark,
not a test) unless ``--check``: then 1 when a target is missed.

Usage: ``python benchmarks/bench_edits.py [--table paper[,corrected]] [--count 30]
[--seed 1] [--show 10] [--depth 10] [--induction 3] [--rlimit N] [--check]``
"""

from __future__ import annotations

import argparse
import collections
import gc
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from calibrate import calibration_line

from baliza.rules import RuleError, RuleErrors, load_text
from baliza.rules.loader import read_source
from baliza.rules.mutate import Mutant, mutants
from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_RLIMIT
from baliza.verify.checks import run_checks
from baliza.verify.solver.options import Options

TARGET_MEDIAN = 1.5
TARGET_MAX = 3.0


@dataclass
class Timing:
    wall: float
    cpu: float
    exit_code: int


@dataclass
class Edit:
    table: str
    mutant: Mutant
    timing: Timing
    base_wall: float
    base_cpu: float

    @property
    def ratio(self) -> float:
        return self.timing.wall / self.base_wall

    @property
    def cpu_ratio(self) -> float:
        return self.timing.cpu / self.base_cpu


def _time_check(text: str, file: str, opts: Options) -> Timing:
    """One ``baliza check`` of ``text``, in-process: loading and every check."""
    gc.collect()
    c0, t0 = time.process_time(), time.perf_counter()
    report = run_checks(load_text(text, file), opts)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return Timing(wall, cpu, report.exit_code)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default="paper",
                    help="bundled table names or paths, comma-separated (default paper)")
    ap.add_argument("--count", type=int, default=30, help="edits generated per table")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--show", type=int, default=10, help="slowest edits listed")
    ap.add_argument("--depth", type=int, default=10)
    ap.add_argument("--induction", type=int, default=3)
    ap.add_argument("--rlimit", type=int, default=DEFAULT_RLIMIT)
    ap.add_argument("--timeout", type=float, default=DEFAULT_BACKSTOP)
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args()
    print(calibration_line())
    opts = Options(depth=args.depth, induction=args.induction, rlimit=args.rlimit,
                   timeout=args.timeout)
    edits: list[Edit] = []
    base_walls: list[float] = []
    bad: list[str] = []
    for source in args.table.split(","):
        text, file = read_source(source)
        name = Path(file).stem
        ms = mutants(text, args.count, seed=args.seed)
        valid: list[Mutant] = []
        for m in ms:
            try:
                load_text(m.text, file)
            except (RuleError, RuleErrors):
                continue
            valid.append(m)
        ops = collections.Counter(m.operator for m in valid)
        print(f"{name}: {len(ms)} edits (seed {args.seed}), {len(ms) - len(valid)} invalid "
              f"(RuleError, skipped), {len(valid)} checked; "
              + ", ".join(f"{k} {v}" for k, v in sorted(ops.items())))
        before = _time_check(text, file, opts)
        walls = [before.wall]
        t_start = time.perf_counter()
        for i, m in enumerate(valid):
            try:
                t = _time_check(m.text, file, opts)
            except Exception as exc:  # an internal error: report it, go on
                bad.append(f"{name} {m.description}: {type(exc).__name__}: {exc}"[:300])
                continue
            after = _time_check(text, file, opts)
            walls.append(after.wall)
            edits.append(Edit(name, m, t, (before.wall + after.wall) / 2,
                              (before.cpu + after.cpu) / 2))
            print(f"  {i + 1:3d}/{len(valid)} {t.wall:7.2f} s (table {after.wall:5.2f} s) "
                  f"ratio {edits[-1].ratio:5.2f}  exit {t.exit_code}  {m.operator}: "
                  f"{m.description}", flush=True)
            before = after
        base_walls += walls
        print(f"{name}: table {statistics.median(walls):.3f} s wall (median of {len(walls)}, "
              f"range {min(walls):.3f}-{max(walls):.3f} s); benchmark "
              f"{time.perf_counter() - t_start:.0f} s")
    for line in bad:
        print("BAD", line)
    if not edits:
        print("no valid edit was checked")
        return 1 if args.check else 0
    print(f"\nslowest {min(args.show, len(edits))} of {len(edits)} edits "
          "(ratio = t(edit) / t(table), wall; CPU ratio beside it):")
    for e in sorted(edits, key=lambda e: -e.ratio)[: args.show]:
        print(f"  {e.ratio:5.2f}x (CPU {e.cpu_ratio:5.2f}x) {e.timing.wall:7.2f} s  "
              f"exit {e.timing.exit_code}  {e.table} {e.mutant.operator}: "
              f"{e.mutant.description}")
    exits = collections.Counter(e.timing.exit_code for e in edits)
    print("exit codes of the edits: " + ", ".join(f"exit {k}: {v}"
                                                 for k, v in sorted(exits.items())))
    ratios = [e.ratio for e in edits]
    cpu = [e.cpu_ratio for e in edits]
    med, worst = statistics.median(ratios), max(ratios)
    print(f"table: {statistics.median(base_walls):.3f} s wall (median of {len(base_walls)} runs)")
    print(f"ratio t(edit)/t(table) over {len(edits)} edits: median {med:.2f}, max {worst:.2f} "
          f"(CPU: median {statistics.median(cpu):.2f}, max {max(cpu):.2f}); "
          f"targets: median <= {TARGET_MEDIAN:g}, max <= {TARGET_MAX:g} -- "
          + ("met" if med <= TARGET_MEDIAN and worst <= TARGET_MAX else "MISSED"))
    print(f"{len(bad)} internal errors")
    missed = med > TARGET_MEDIAN or worst > TARGET_MAX or bool(bad)
    return 1 if args.check and missed else 0


if __name__ == "__main__":
    sys.exit(main())
