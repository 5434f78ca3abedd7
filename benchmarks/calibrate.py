"""The calibration line every benchmark prints beside its absolute times.

These machines vary several-fold in speed from day to day (shared cores, other
jobs). An absolute time means something only next to the time of a fixed
workload measured in the same run, on the same machine: :func:`calibration`
times a fixed pure-Python loop and a fixed numpy workload (best of 3, so a
momentary stall does not count) and :func:`calibration_line` formats them with
the date, the interpreter, numpy and the CPU. To compare two machines or two
days, divide each absolute time by the calibration printed beside it.

Run it alone: ``python benchmarks/calibrate.py``.
"""

from __future__ import annotations

import datetime
import os
import platform
import time

import numpy as np


def _python_workload() -> float:
    acc = 0.0
    for i in range(1, 1_000_000):
        acc += (i % 7) * 0.5 - (i % 3) / i
    return acc


def _numpy_workload() -> float:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((50_000, 4))
    total = 0.0
    for _ in range(20):
        b = np.sin(a) * np.cos(a[:, ::-1]) + np.hypot(a, 1.0)
        total += float(np.sum(b[b > 0.1]))
    return total


def _best(fn: object, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return best


def calibration() -> dict[str, float]:
    """Seconds of the fixed pure-Python and numpy workloads on this machine now."""
    return {"python": _best(_python_workload), "numpy": _best(_numpy_workload)}


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def calibration_line(values: dict[str, float] | None = None) -> str:
    """``calibration: python 0.081 s, numpy 0.155 s (date, Python, numpy, cores, CPU)``."""
    v = values if values is not None else calibration()
    return (f"calibration: python {v['python']:.3f} s, numpy {v['numpy']:.3f} s "
            f"({datetime.date.today().isoformat()}, Python {platform.python_version()}, "
            f"numpy {np.__version__}, {os.cpu_count()} cores, {_cpu()})")


if __name__ == "__main__":
    print(calibration_line())
