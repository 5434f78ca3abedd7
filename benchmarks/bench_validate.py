"""Loading time against table size: ``baliza validate`` must grow linearly.

Builds the bundled ``paper`` table with N extra params (each reading the one
before it, as derived quantities do) and one unknown name in the last one, and
times the whole load (read, YAML, schema, model, semantics; the error included)
for N = 500, 1000, 2000, 4000. Prints the time per param and the ratio
t(4000) / t(1000): about 4 for linear growth (target <= 6), 16 for quadratic.

Usage: ``python benchmarks/bench_validate.py``
"""

from __future__ import annotations

import sys
import time

from calibrate import calibration_line

from baliza.rules import bundled_tables, collect_errors

SIZES = (500, 1000, 2000, 4000)


def table_text(n: int) -> str:
    base = open(bundled_tables()["paper"], encoding="utf-8").read()
    lines = [f"  k{i}: k{i - 1} + 1" if i else "  k0: 1" for i in range(n)]
    lines.append(f"  k{n}: k{n - 1} + nonexistent")
    return base.replace("\nparams:\n", "\nparams:\n" + "\n".join(lines) + "\n", 1)


def timed(n: int, tmp: str) -> float:
    path = f"{tmp}/t{n}.yaml"
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(table_text(n))
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        errors = collect_errors(path)
        best = min(best, time.perf_counter() - t0)
    assert len(errors) == 1 and "unknown name 'nonexistent'" in str(errors[0]), errors
    return best


def main() -> int:
    import tempfile

    print(calibration_line())
    with tempfile.TemporaryDirectory() as tmp:
        times = {n: timed(n, tmp) for n in SIZES}
    for n, t in times.items():
        print(f"N = {n:5d}: {t * 1e3:8.1f} ms  ({t / n * 1e6:6.1f} us per param)")
    ratio = times[4000] / times[1000]
    print(f"ratio t(4000) / t(1000) = {ratio:.2f} (linear: 4; target <= 6)")
    return 0 if ratio <= 6 else 1


if __name__ == "__main__":
    sys.exit(main())
