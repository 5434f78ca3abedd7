"""Wall time of ``baliza check TABLE`` as a subprocess (start-up included), as ratios.

Usage: ``python benchmarks/bench_check.py [RUNS] [TABLE]``. Runs ``baliza validate
TABLE`` (start-up and loading only) and ``baliza check TABLE --format json`` RUNS
times each, interleaved so both see the same machine load, and prints every run
(wall and the child's CPU time, which a loaded machine disturbs less), the
medians, and two ratios measured in this run:

* check / validate: what the z3 checks cost on top of starting and loading;
* check / calibration: the check in units of the fixed workload of
  ``calibrate.py`` (its pure-Python part), comparable across machines.

Target: check / calibration <= 40 for ``paper`` (about 4.5 s on a machine whose
calibration reads 0.11 s).
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from calibrate import calibration, calibration_line

TARGET = 40.0


def _run(cmd: list[str], root: Path) -> tuple[float, float, int, str]:
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return dt, cpu, proc.returncode, proc.stderr


def main() -> int:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    table = sys.argv[2] if len(sys.argv) > 2 else "paper"
    cal = calibration()
    print(calibration_line(cal))
    root = Path(__file__).resolve().parent.parent
    base = [sys.executable, "-m", "baliza"]
    walls: dict[str, list[float]] = {"validate": [], "check": []}
    cpus: dict[str, list[float]] = {"validate": [], "check": []}
    for i in range(runs):
        for name, extra in (("validate", []), ("check", ["--format", "json"])):
            dt, cpu, code, err = _run([*base, name, table, *extra], root)
            if code not in (0, 1, 3):
                print(err, file=sys.stderr)
                return code
            walls[name].append(dt)
            cpus[name].append(cpu)
            print(f"run {i + 1}: {name:8s} {dt:6.3f} s wall, {cpu:6.3f} s CPU (exit {code})")
    med = {k: statistics.median(v) for k, v in walls.items()}
    medc = {k: statistics.median(v) for k, v in cpus.items()}
    print(f"median of {runs}: validate {med['validate']:.3f} s wall ({medc['validate']:.3f} CPU), "
          f"check {med['check']:.3f} s wall ({medc['check']:.3f} CPU)  (baliza check {table})")
    ratio = med["check"] / cal["python"]
    print(f"check / validate: {med['check'] / med['validate']:.1f}x; check / calibration: "
          f"{ratio:.1f} (target <= {TARGET:g})")
    return 0 if ratio <= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
