"""Wall time of ``baliza check paper`` as a subprocess (start-up included).

Usage: ``python benchmarks/bench_check.py [RUNS] [TABLE]``; prints every run and
the median. Target: < 2 s on a 2-core machine.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    table = sys.argv[2] if len(sys.argv) > 2 else "paper"
    cmd = [sys.executable, "-m", "verify", "check", table, "--format", "json"]
    root = Path(__file__).resolve().parent.parent
    times = []
    for i in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
        dt = time.perf_counter() - t0
        if proc.returncode not in (0, 1, 3):
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        times.append(dt)
        print(f"run {i + 1}: {dt:.3f} s (exit {proc.returncode})")
    print(f"median of {runs}: {statistics.median(times):.3f} s  (baliza check {table})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
