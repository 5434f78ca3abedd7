"""Wall time of ``baliza diff OLD NEW`` as a subprocess (start-up included), as ratios.

Usage: ``python benchmarks/bench_diff.py [RUNS] [OLD] [NEW]`` (default 3, ``paper``,
``corrected``). Runs ``baliza check OLD``, ``baliza check NEW``, ``baliza diff OLD
NEW`` and ``baliza diff OLD OLD`` RUNS times each, interleaved so that all see the
same machine load, and prints every run, the medians and the ratios measured in
this run:

* diff / (check OLD + check NEW): what the diff costs on top of the two analyses
  it runs (the per-state z3 questions, the witnesses, the reachability);
* diff / calibration: in units of the fixed pure-Python workload of
  ``calibrate.py``, comparable across machines.

Target: diff / (check OLD + check NEW) <= 2.5 for ``paper`` -> ``corrected``.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from calibrate import calibration, calibration_line

TARGET = 2.5


def _run(cmd: list[str], root: Path) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
    return time.perf_counter() - t0, proc.returncode, proc.stderr


def main() -> int:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    old = sys.argv[2] if len(sys.argv) > 2 else "paper"
    new = sys.argv[3] if len(sys.argv) > 3 else "corrected"
    cal = calibration()
    print(calibration_line(cal))
    root = Path(__file__).resolve().parent.parent
    base = [sys.executable, "-m", "baliza"]
    jobs = {f"check {old}": ["check", old, "--format", "json"],
            f"check {new}": ["check", new, "--format", "json"],
            f"diff {old} {new}": ["diff", old, new, "--format", "json"],
            f"diff {old} {old}": ["diff", old, old, "--format", "json"]}
    walls: dict[str, list[float]] = {k: [] for k in jobs}
    for i in range(runs):
        for name, args in jobs.items():
            dt, code, err = _run([*base, *args], root)
            if code not in (0, 1, 3):
                print(err, file=sys.stderr)
                return code
            walls[name].append(dt)
            print(f"run {i + 1}: {name:24s} {dt:7.3f} s wall (exit {code})")
    med = {k: statistics.median(v) for k, v in walls.items()}
    checks = med[f"check {old}"] + med[f"check {new}"]
    ratio = med[f"diff {old} {new}"] / checks
    print("medians: " + ", ".join(f"{k} {v:.2f} s" for k, v in med.items()))
    print(f"diff {old} {new} / (check {old} + check {new}) = {ratio:.2f} (target <= {TARGET}); "
          f"= {med[f'diff {old} {new}'] / cal['python']:.1f}x the python calibration; "
          f"diff {old} {old} = {med[f'diff {old} {old}'] / cal['python']:.1f}x")
    return 0 if ratio <= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
