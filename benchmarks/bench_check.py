"""Wall time of ``baliza check paper`` as a subprocess (start-up included).

Usage: ``python benchmarks/bench_check.py [RUNS] [TABLE]``; prints every run (wall
and the child's CPU time, which a loaded machine disturbs less) and the medians.
Target: < 2 s on a 2-core machine.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from calibrate import calibration_line


def main() -> int:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    table = sys.argv[2] if len(sys.argv) > 2 else "paper"
    cmd = [sys.executable, "-m", "baliza", "check", table, "--format", "json"]
    root = Path(__file__).resolve().parent.parent
    print(calibration_line())
    times, cpus = [], []
    for i in range(runs):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
        dt = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        if proc.returncode not in (0, 1, 3):
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        times.append(dt)
        cpus.append(cpu)
        print(f"run {i + 1}: {dt:.3f} s wall, {cpu:.3f} s CPU (exit {proc.returncode})")
    print(f"median of {runs}: {statistics.median(times):.3f} s wall, "
          f"{statistics.median(cpus):.3f} s CPU  (baliza check {table})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
