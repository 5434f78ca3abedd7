"""Benchmark of the batch kernel (issue #6); every ratio is measured in this one run.

1. Per maneuver: ``--ref`` reference runs (``baliza.verify.closedloop.world.simulate``,
   trace off) against one batch of ``--lanes`` lanes of the same kind of
   scenarios (``baliza.verify.sweep.batch.simulate_batch``); ratio of the
   per-maneuver times. Target: >= 100x.
2. Closed-loop vehicle-steps per second against a bare numpy loop of the same
   size (kinematics ``step_arc_np`` + an exact rectangle-vs-obstacle
   separating-axis test of every lane against its own three obstacles, every
   step, no controller, no sensors). Target: >= 0.5x the bare loop.
3. The full Fig. 9 grid (d from 0.15 W to 0.40 W in 1 mm steps = 66 values, p
   from p_min to 2 L in 100 steps, noise-free, ``--workers`` processes) wall
   time, as a ratio to the numpy workload of ``calibrate.py`` measured in the same
   run. Target: <= 50 (about 10 s on a machine whose calibration reads 0.2 s).

CPU and wall times are printed: on a shared machine the wall times of the
others' jobs leak in, CPU time of this process less so.

Run::

    .venv/bin/python benchmarks/bench_batch.py [--table paper] [--ref 20] [--lanes 1000]
        [--workers 2] [--skip-grid]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from calibrate import calibration, calibration_line

ROOT = Path(__file__).resolve().parents[1]

from baliza.rules import load  # noqa: E402
from baliza.sim.batch import BatchWorld  # noqa: E402
from baliza.sim.vehicle import VehicleParams, step_arc_np  # noqa: E402
from baliza.verify.closedloop.world import Scenario, build_world, simulate, vehicle_of  # noqa: E402
from baliza.verify.sweep.batch import simulate_batch  # noqa: E402
from baliza.verify.sweep.grid import SweepSpec, default_ranges, linspace, sweep  # noqa: E402

T = TypeVar("T")


def scenarios(table_name: str, n: int, seed: int) -> list[Scenario]:
    """``n`` paper scenarios, d and p uniform over section 5's ranges."""
    table = load(table_name)
    (d_lo, d_hi, _), (p_lo, p_hi, _) = default_ranges(table)
    rng = np.random.default_rng(seed)
    return [Scenario(float(d), float(p)) for d, p in
            zip(rng.uniform(d_lo, d_hi, n), rng.uniform(p_lo, p_hi, n), strict=True)]


def timed(fn: Callable[[], T]) -> tuple[T, float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def bare_loop(bw: BatchWorld, vehicle: VehicleParams, steps: int, dt: float) -> int:
    """Kinematics + exact SAT collision test of every lane against its obstacles, every step.

    The commands follow a fixed S-shaped profile so the test does real work;
    hitting lanes are frozen (masked), not retired. Returns lane-steps done.
    """
    n = bw.n
    x, y, phi = bw.start[:, 0].copy(), bw.start[:, 1].copy(), bw.start[:, 2].copy()
    hw, xr, xf = vehicle.W / 2, -vehicle.b, vehicle.L - vehicle.b
    lx = np.array([xr, xf, xf, xr])[:, None]
    ly = np.array([-hw, -hw, hw, hw])[:, None]
    rect = bw.rect  # (n, K, 6)
    ocx, ocy, oc, os_, ohx, ohy = (rect[..., j] for j in range(6))
    opx = bw.poly[..., 0].transpose(2, 0, 1)  # (4, n, K)
    opy = bw.poly[..., 1].transpose(2, 0, 1)
    alive = np.ones(n, dtype=bool)
    for k in range(steps):
        v = np.where(alive, 100.0 if k < steps // 2 else -50.0, 0.0)
        th = np.where(k % 400 < 200, 0.3, -0.3)
        x, y, phi = step_arc_np(x, y, phi, v, th, dt, vehicle.l)
        c, s = np.cos(phi), np.sin(phi)
        px = x + c * lx - s * ly  # (4, n)
        py = y + s * lx + c * ly
        # car corners in each obstacle's frame (4, n, K), obstacle corners in the car frame
        dx = px[:, :, None] - ocx
        dy = py[:, :, None] - ocy
        qx = dx * oc + dy * os_
        qy = dy * oc - dx * os_
        sep = (qx.max(0) < -ohx) | (qx.min(0) > ohx) | (qy.max(0) < -ohy) | (qy.min(0) > ohy)
        ccx = x + c * vehicle.centre_offset
        ccy = y + s * vehicle.centre_offset
        ex = opx - ccx[:, None]
        ey = opy - ccy[:, None]
        rx = ex * c[:, None] + ey * s[:, None]
        ry = ey * c[:, None] - ex * s[:, None]
        sep |= (rx.max(0) < -vehicle.L / 2) | (rx.min(0) > vehicle.L / 2) \
            | (ry.max(0) < -hw) | (ry.min(0) > hw)
        alive &= sep.all(axis=1)
    return n * steps


#: the Fig. 9 grid in units of the numpy calibration workload (10 s at 0.2 s)
GRID_TARGET = 50.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--table", default="paper")
    ap.add_argument("--ref", type=int, default=20, help="reference runs")
    ap.add_argument("--lanes", type=int, default=1000, help="lanes of the batch")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-grid", action="store_true")
    args = ap.parse_args()
    table = load(args.table)
    veh = vehicle_of(table)

    cal = calibration()
    print(calibration_line(cal))
    print(f"table {args.table}; numpy {np.__version__}")
    # 1. per maneuver ------------------------------------------------------------
    ref_scs = scenarios(args.table, args.ref, args.seed)
    _, ref_w, ref_c = timed(lambda: [simulate(table, sc, record=False) for sc in ref_scs])
    bat_scs = scenarios(args.table, args.lanes, args.seed + 1)
    simulate_batch(table, bat_scs[:8])  # warm-up (imports, compilation)
    run, bat_w, bat_c = timed(lambda: simulate_batch(table, bat_scs))
    _, fast_w, fast_c = timed(lambda: simulate_batch(table, bat_scs, track_clearance=False))
    per_ref_w, per_ref_c = ref_w / args.ref, ref_c / args.ref
    per_bat_w, per_bat_c = bat_w / args.lanes, bat_c / args.lanes
    steps = int(run.result.ticks.sum())
    print(f"[1] reference: {per_ref_w * 1e3:8.2f} ms/maneuver wall, {per_ref_c * 1e3:8.2f} cpu "
          f"({args.ref} runs)")
    print(f"    batch:     {per_bat_w * 1e3:8.3f} ms/maneuver wall, {per_bat_c * 1e3:8.3f} cpu "
          f"({args.lanes} lanes, worlds included)")
    print(f"    ratio:     {per_ref_w / per_bat_w:8.1f}x wall, {per_ref_c / per_bat_c:8.1f}x cpu "
          f"(target >= 100x); reference collision checks in the batch: "
          f"{run.result.reference_checks}")
    print(f"    batch without the exact min-clearance bookkeeping: {fast_w / args.lanes * 1e3:8.3f}"
          f" ms/maneuver wall -> {per_ref_w / (fast_w / args.lanes):6.1f}x")
    # 2. vehicle-steps per second vs the bare loop -----------------------------------
    worlds = [build_world(table, sc) for sc in bat_scs]
    bw = BatchWorld.from_worlds(worlds)
    mean_steps = max(1, steps // args.lanes)
    _, bare_w, bare_c = timed(lambda: bare_loop(bw, veh, mean_steps, 0.02))
    bare_rate_w = args.lanes * mean_steps / bare_w
    bare_rate_c = args.lanes * mean_steps / bare_c
    rate_w, rate_c = steps / bat_w, steps / bat_c
    print(f"[2] batch closed loop: {rate_w / 1e6:6.3f} M vehicle-steps/s wall "
          f"({rate_c / 1e6:6.3f} cpu); bare kinematics+collision loop: {bare_rate_w / 1e6:6.3f} "
          f"wall ({bare_rate_c / 1e6:6.3f} cpu)")
    print(f"    ratio: {rate_w / bare_rate_w:5.2f}x wall, {rate_c / bare_rate_c:5.2f}x cpu "
          f"(target >= 0.5x)")
    # 3. the full Fig. 9 grid ---------------------------------------------------------
    if not args.skip_grid:
        (d_lo, d_hi, n_d), (p_lo, p_hi, n_p) = default_ranges(table)
        spec = SweepSpec(args.table, linspace(d_lo, d_hi, n_d), linspace(p_lo, p_hi, n_p))
        res, grid_w, grid_c = timed(lambda: sweep(spec, workers=args.workers))
        counts = ", ".join(f"{k} {v}" for k, v in res.counts().items() if v)
        print(f"[3] Fig. 9 grid {n_d} x {n_p} = {n_d * n_p} cells, {args.workers} workers: "
              f"{grid_w:6.2f} s wall = {grid_w / cal['numpy']:.1f} x the numpy calibration "
              f"(target <= {GRID_TARGET:g}, about 10 s where it reads 0.2 s); {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
