"""Benchmark of ``baliza certify`` (issue 11); every ratio is measured in this one run.

1. The 66 x 100 noise-free sweep of the table (``verify.sweep.grid.sweep``, the
   paper's Fig. 9 grid, ``--workers`` processes): wall time, before the certificate
   and again after it (the ratio is against the mean of the two: the machine's speed
   drifts over minutes).
2. The noise-free certificate of the same domain (``verify.certify.cells.certify``,
   ``--cell`` / ``--min-cell``, every scan phase, start 239..241 mm, ``--workers``
   processes): wall time, the ratio to the sweep (target: <= 20x on 2 cores), the
   area decided, the cells per verdict, and the certified edges against the
   verifier's p*(d) (``verify.certify.report.tightness``).
3. Soundness sample: ``--sample`` reference runs (seeded random d, p, start and scan
   phase) inside decided cells, each checked against its cell's verdict; every
   disagreement is printed and makes the script exit 1.

``--d A:B`` / ``--p A:B`` restrict both to a part of the domain (the sweep keeps the
density of the 66 x 100 grid there). ``--laser-abs MM``, ``--laser-rel R``,
``--compass DEG`` and ``--odometer-rel R`` certify with bounded errors instead (the
ratio is then the bounded-error ratio against the same noise-free sweep; the
soundness sample, which runs noise-free reference runs, is skipped: the tests
sample bounded errors). Times are wall and CPU (this process and its
workers): on a shared machine the CPU ratio is the one to read.

Run::

    .venv/bin/python benchmarks/bench_certify.py [--table paper] [--workers 2]
        [--cell 2.5] [--min-cell 1.25] [--d A:B] [--p A:B] [--sample 200] [--skip-sweep]
        [--laser-abs MM] [--laser-rel R] [--compass DEG] [--odometer-rel R]
        [--json-out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import resource
import sys
import time

import numpy as np
from calibrate import calibration, calibration_line

from baliza.rules import load
from baliza.verify.certify.cells import (
    CertifyResult,
    CertifySpec,
    certify,
    grid_size,
    phase_seconds,
)
from baliza.verify.certify.report import tightness, tightness_text
from baliza.verify.closedloop.world import Scenario, simulate
from baliza.verify.sweep.grid import SweepSpec, default_ranges, linspace, sweep


def agrees(verdict: str, kind: str, passed: bool) -> bool:
    """Whether a reference run's outcome is allowed by its cell's verdict."""
    if verdict == "parks":
        return kind == "parked" and passed
    if verdict == "parks-short":
        return kind == "parked"
    if verdict == "refuses":
        return kind == "refused"
    if verdict == "safe":
        return kind not in ("collision", "controller_error")
    return True


def sample(result: CertifyResult, table_name: str, n: int, seed: int) -> tuple[int, int]:
    """``n`` reference runs in decided cells; returns (runs, disagreements)."""
    table = load(table_name)
    cells = [c for c in result.cells if c.verdict in ("parks", "parks-short", "refuses",
                                                      "safe")]
    if not cells:
        return 0, 0
    rng = np.random.default_rng(seed)
    areas = np.array([c.area for c in cells])
    bad = 0
    spec = result.spec
    for _ in range(n):
        c = cells[int(rng.choice(len(cells), p=areas / areas.sum()))]
        d0, d1, p0, p1 = c.box
        d, p = float(rng.uniform(d0, d1)), float(rng.uniform(p0, p1))
        start = float(rng.uniform(*spec.start))
        m = int(rng.choice(spec.phases))
        sc = Scenario(d, p, world={"start_offset": start}, scan_phase=phase_seconds(m, spec.dt))
        out = simulate(table, sc, record=False)
        if not agrees(c.verdict, out.kind, out.acceptance.passed):
            bad += 1
            print(f"  DISAGREES: cell {c.box} {c.verdict}, run {out.kind}: "
                  f"{sc.replay_command(table_name)}")
    return n, bad


def cpu() -> float:
    """[s] CPU time of this process and its finished workers."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def span(text: str | None, lo: float, hi: float) -> tuple[float, float]:
    if text is None:
        return lo, hi
    a, b = (float(x) for x in text.split(":"))
    return a, b


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default="paper")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cell", type=float, default=2.5)
    ap.add_argument("--min-cell", type=float, default=1.25)
    ap.add_argument("--d", metavar="A:B", help="part of the domain along d [mm]")
    ap.add_argument("--p", metavar="A:B", help="part of the domain along p [mm]")
    ap.add_argument("--sample", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--json-out", metavar="FILE", help="write the certificate's JSON here")
    ap.add_argument("--laser-abs", type=float, default=0.0, help="laser error bound [mm]")
    ap.add_argument("--laser-rel", type=float, default=0.0,
                    help="laser error bound, relative to the reading")
    ap.add_argument("--compass", type=float, default=0.0, help="compass error bound [deg]")
    ap.add_argument("--odometer-rel", type=float, default=0.0,
                    help="odometer scale error bound (relative)")
    args = ap.parse_args()
    print(calibration_line(calibration()))
    table = load(args.table)
    (d_lo, d_hi, n_d), (p_lo, p_hi, n_p) = default_ranges(table)
    (d0, d1), (p0, p1) = span(args.d, d_lo, d_hi), span(args.p, p_lo, p_hi)
    n_d = max(2, round(n_d * (d1 - d0) / (d_hi - d_lo)))
    n_p = max(2, round(n_p * (p1 - p0) / (p_hi - p_lo)))
    sweep_s = sweep_c = math.nan
    spec = SweepSpec(args.table, linspace(d0, d1, n_d), linspace(p0, p1, n_p))

    def timed_sweep(when: str) -> tuple[float, float]:
        t0, c0 = time.perf_counter(), cpu()
        sweep(spec, workers=args.workers)
        s_, c_ = time.perf_counter() - t0, cpu() - c0
        print(f"sweep {args.table} ({when}): d {d0:g}..{d1:g} x p {p0:g}..{p1:g} mm, {n_d} x "
              f"{n_p} cells, noise-free, {args.workers} workers: {s_:.1f} s wall, "
              f"{c_:.1f} s CPU")
        return s_, c_

    if not args.skip_sweep:
        sweep_s, sweep_c = timed_sweep("before")
    errors = {"laser_abs": args.laser_abs, "laser_rel": args.laser_rel,
              "compass": math.radians(args.compass), "odometer_rel": args.odometer_rel}
    bounded = any(v != 0.0 for v in errors.values())
    cspec = CertifySpec(args.table, (d0, d1), (p0, p1), cell=args.cell,
                        min_cell=args.min_cell, **errors)
    # the default budget, or room for every first cell and a split of each
    cspec = dataclasses.replace(cspec, budget=max(cspec.budget, 5 * grid_size(cspec)))
    t0, c0 = time.perf_counter(), cpu()
    result = certify(cspec, table, workers=args.workers)
    cert_s, cert_c = time.perf_counter() - t0, cpu() - c0
    if not args.skip_sweep:
        # the machine's speed drifts over a long certificate: the sweep again after it,
        # and the ratio against the mean of the two
        after_s, after_c = timed_sweep("after")
        print(calibration_line(calibration()) + " (after)")
        sweep_s, sweep_c = (sweep_s + after_s) / 2, (sweep_c + after_c) / 2
    counts = result.counts()
    what = (f"laser +/-{args.laser_abs:g} mm +/-{100 * args.laser_rel:g} %, compass "
            f"+/-{args.compass:g} deg, odometer +/-{100 * args.odometer_rel:g} %"
            if bounded else "noise-free")
    print(f"certify {args.table} ({what}): cell {args.cell:g} mm, min {args.min_cell:g} mm, "
          f"{result.analysed} cells analysed, {args.workers} workers: {cert_s:.1f} s wall, "
          f"{cert_c:.1f} s CPU"
          + (f" = {cert_s / sweep_s:.1f}x the sweeps' mean wall time, {cert_c / sweep_c:.1f}x "
             "their CPU time (target <= 20x)" if sweep_s == sweep_s else ""))
    print("  " + ", ".join(f"{k} {v}" for k, v in counts.items() if v)
          + f"; decided {100 * result.decided_fraction():.2f} % of the area")
    print("  " + tightness_text(tightness(result, table)))
    if args.json_out:
        import json

        with open(args.json_out, "w", encoding="utf-8") as fh:
            json.dump(result.to_json(), fh, indent=1)
    if bounded:
        print("soundness sample: skipped (its reference runs are noise-free; the tests "
              "sample bounded errors)")
        return 0
    runs, bad = sample(result, args.table, args.sample, args.seed)
    print(f"soundness sample: {runs} reference runs in decided cells, {bad} disagree")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
