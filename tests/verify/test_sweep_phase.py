"""``baliza sweep --scan-phase``: the batch kernel scans when the reference does.

* the batch kernel (``simulate_batch``, lanes of different phases in one batch,
  noise off and on) ends every run as the reference ``simulate`` with
  ``Scenario(scan_phase=...)`` does: same transitions at the same ticks, outcome,
  states, final pose and metrics;
* ``--scan-phase random`` draws the documented phase per run: the same for the same
  seed, another for another seed; every row records its phases and a replay
  command that ``baliza sim`` replays;
* bad values are usage errors (exit 2, one line).
"""

from __future__ import annotations

import json
import math
import shlex
import struct

import numpy as np
import pytest

from baliza.main import main
from baliza.rules import load
from baliza.sim import World
from baliza.sim.batch import run_batch
from baliza.verify.closedloop.world import Scenario, simulate
from baliza.verify.sweep.batch import simulate_batch
from baliza.verify.sweep.grid import SweepSpec, random_phase, run_chunk, spec_stamp

POSE_TOL = 1e-6
#: mid-step phases, and 0.04 on a step: there ``k dt`` and ``0.04 + j 0.1`` differ in the
#: last bits either way, and the scan tolerance (``t >= next - 1e-9``) decides
PHASES = (0.0, 0.03, 0.04, 0.05, 0.09)
#: refused (R < R_min), parked, parked (another d)
CELLS = ((45.0, 900.0), (65.0, 900.0), (90.0, 820.0))


def _assert_same(table_name: str, scenarios: list[Scenario]) -> list[float]:
    """Batch against reference, lane by lane; returns the reference end times [s]."""
    table = load(table_name)
    batch = simulate_batch(table, scenarios)
    times = []
    for i, sc in enumerate(scenarios):
        ref = simulate(table, sc)
        got = batch.outcome(i)
        where = sc.replay_command(table_name)
        assert ref.trace is not None
        fired_ref = [(k, tid) for k, tid in enumerate(ref.trace.transition) if tid]
        fired = [(k, tid) for k, tid in batch.fired[i] if k < len(ref.trace.t)]
        assert fired == fired_ref, where
        assert got.kind == ref.kind, where
        assert got.states == ref.states, where
        assert got.state == ref.state, where
        assert got.acceptance.criteria == ref.acceptance.criteria, where
        assert abs(got.time_s - ref.time_s) <= POSE_TOL, where
        for a, b in zip(got.final_pose.as_tuple(), ref.final_pose.as_tuple(), strict=True):
            assert abs(a - b) <= POSE_TOL, where
        for name in ("heading_error", "lateral_offset", "gap_front", "gap_rear",
                     "centring_error", "maneuver_time_s"):
            a, b = getattr(got.metrics, name), getattr(ref.metrics, name)
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= POSE_TOL, (where, name)
        for k, v in ref.metrics.min_clearance.items():
            assert abs(got.metrics.min_clearance[k] - v) <= POSE_TOL, (where, k)
        times.append(ref.time_s)
    return times


def test_batch_kernel_scans_as_the_reference_noise_free() -> None:
    # all phases in one batch: lanes whose scans fall on different steps
    scs = [Scenario(d, p, scan_phase=ph) for d, p in CELLS for ph in PHASES]
    times = _assert_same("paper", scs)
    # not vacuous: the timing of the scans changes the run (65 x 900 parks at other times)
    parked = {sc.scan_phase: t for sc, t in zip(scs, times, strict=True)
              if (sc.d, sc.p) == (65.0, 900.0)}
    assert len(set(parked.values())) > 1, parked


def test_batch_kernel_scans_as_the_reference_with_noise() -> None:
    # noisy lanes of different phases draw their laser noise at different steps
    scs = [Scenario(d, p, scan_phase=ph, noise=True, seed=s)
           for (d, p), s in zip(CELLS[:2], (3, 11), strict=True)
           for ph in (0.0, 0.011, 0.09)]
    _assert_same("corrected", scs)


def test_run_batch_alone_uses_the_scan_phase_and_checks_it() -> None:
    from baliza.fsm.batch import KernelController
    from baliza.verify.closedloop.world import vehicle_of

    table = load("paper")
    worlds = [World.paper(65.0, 900.0, vehicle=vehicle_of(table))] * 2
    res = run_batch(KernelController(table), worlds, vehicle=vehicle_of(table),
                    scan_phase=[0.0, 0.05])
    ref = [simulate(table, Scenario(65.0, 900.0, scan_phase=ph)) for ph in (0.0, 0.05)]
    assert list(res.time_s) == pytest.approx([r.time_s for r in ref], abs=POSE_TOL)
    for bad in (0.1, -0.01, math.nan):
        with pytest.raises(ValueError, match="scan_phase"):
            run_batch(KernelController(table), worlds, vehicle=vehicle_of(table),
                      scan_phase=bad)


def _documented_phase(d: float, p: float, seed: int) -> float:
    """The formula of the module docstring of ``verify.sweep.grid``, written out."""
    bits = [struct.unpack("<Q", struct.pack("<d", v))[0] for v in (d, p)]
    return 0.1 * float(np.random.default_rng([seed, *bits]).random())


def test_random_phase_is_reproducible_per_seed_and_recorded() -> None:
    spec = SweepSpec("paper", (60.0, 70.0), (900.0,), seeds=3, scan_phase="random")
    rows = run_chunk(spec, spec.cells())
    again = run_chunk(spec, spec.cells())
    assert rows == again  # same seeds: the same phases, the same runs
    for row in rows:
        d, p = float(row["d"]), float(row["p"])
        phases = [float(v) for v in row["scan_phase"].split(";")]
        assert phases == [_documented_phase(d, p, s) for s in range(3)]
        assert phases == [random_phase(d, p, s) for s in range(3)]
        assert len(set(phases)) == 3 and all(0.0 <= v < 0.1 for v in phases)
        assert f"--scan-phase {phases[0]!r}" in row["replay"]
    # another cell draws other phases for the same seeds
    assert rows[0]["scan_phase"] != rows[1]["scan_phase"]
    assert random_phase(60.0, 900.0, 0) != random_phase(60.0, 900.0, 1)


def test_fixed_phase_rows_and_the_stamp() -> None:
    fixed = SweepSpec("paper", (65.0,), (900.0,), scan_phase=0.05)
    (row,) = run_chunk(fixed, fixed.cells())
    assert row["scan_phase"] == "0.05" and row["replay"].endswith("--scan-phase 0.05")
    zero = SweepSpec("paper", (65.0,), (900.0,))
    (row0,) = run_chunk(zero, zero.cells())
    assert row0["scan_phase"] == "0.0" and "--scan-phase" not in row0["replay"]
    stamps = {json.dumps(spec_stamp(s), sort_keys=True) for s in
              (zero, fixed, SweepSpec("paper", (65.0,), (900.0,), scan_phase="random"))}
    assert len(stamps) == 3  # --resume refuses a CSV of another phase
    with pytest.raises(ValueError, match="scan_phase"):
        SweepSpec("paper", (65.0,), (900.0,), scan_phase=0.1)


def test_row_replay_command_replays_the_run(capsys: pytest.CaptureFixture[str]) -> None:
    spec = SweepSpec("paper", (65.0,), (900.0,), scan_phase="random")
    (row,) = run_chunk(spec, spec.cells())
    argv = shlex.split(row["replay"])
    assert argv[:2] == ["baliza", "sim"] and "--scan-phase" in argv
    assert main([*argv[1:], "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "->".join(data["states"]) == row["states"]
    assert data["time_s"] == pytest.approx(float(row["time_s"]), rel=1e-5)
    assert data["replay"] == row["replay"]


@pytest.mark.parametrize("bad", ["0.1", "-0.01", "nan", "inf", "abc", "random1", ""])
def test_cli_bad_scan_phase_is_a_usage_error(bad: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["sweep", "paper", "--quiet", "--workers", "1", "--d", "65", "--p", "900",
                 "--scan-phase", bad])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("baliza sweep: error: --scan-phase: "), err
    assert len(err.strip().splitlines()) == 1, err


def test_cli_scan_phase_random_in_the_csv(tmp_path: pytest.TempPathFactory,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    import csv
    from pathlib import Path

    out = Path(str(tmp_path)) / "s.csv"
    argv = ["sweep", "paper", "--quiet", "--workers", "1", "--d", "60:70:2", "--p", "900",
            "--seeds", "2", "--scan-phase", "random", "--out", str(out)]
    assert main(argv) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [len(r["scan_phase"].split(";")) for r in rows] == [2, 2]
    capsys.readouterr()
    assert main([*argv, "--resume"]) == 0  # the same phases: the rows are this sweep's
    assert "resumed 2 cells" in capsys.readouterr().out
