"""``baliza sweep --resume`` loses nothing and invents nothing.

A sweep killed at random points (SIGKILL, also inside a write) and resumed, or a
CSV cut at a random byte and resumed, ends with exactly the cells of an
uninterrupted run: the same outcomes, nothing duplicated, nothing missing. A CSV
of another sweep is refused.
"""

from __future__ import annotations

import csv
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from baliza.main import main
from baliza.verify.sweep.grid import (
    ResumeMismatch,
    SweepSpec,
    csv_columns,
    linspace,
    read_resume,
    sweep,
    sweep_id,
)

#: the grid of these tests, (lo, hi, n) [mm]: the same for the library and the command line
D_RANGE, P_RANGE = (45.0, 90.0, 3), (700.0, 950.0, 4)
ARGS = ["--d", "{:g}:{:g}:{}".format(*D_RANGE), "--p", "{:g}:{:g}:{}".format(*P_RANGE)]


def _cells(path: Path) -> list[tuple[float, float, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert all(list(r) == csv_columns() for r in rows)
    return sorted((float(r["d"]), float(r["p"]), r["outcome"]) for r in rows)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[float, float,
                                                                                 str]]]:
    out = tmp_path_factory.mktemp("ref") / "ref.csv"
    sweep(_spec(), out=out, chunk=1)
    return out, _cells(out)


def _spec() -> SweepSpec:
    return SweepSpec("paper", linspace(*D_RANGE), linspace(*P_RANGE))


def test_cut_at_random_bytes_then_resume(reference: tuple[Path, list[tuple[float, float, str]]],
                                         tmp_path: Path) -> None:
    ref_path, ref = reference
    data = ref_path.read_bytes()
    rng = random.Random(0)
    for cut in sorted(rng.sample(range(1, len(data)), 6)) + [len(data) - 1]:
        out = tmp_path / f"cut{cut}.csv"
        out.write_bytes(data[:cut])
        kept = read_resume(out, _spec())
        torn = not data[:cut].endswith(b"\n")
        assert kept.torn == torn
        res = sweep(_spec(), out=out, resume=True, chunk=2)
        assert res.resumed == len(kept.rows) and res.ran == len(ref) - len(kept.rows)
        assert _cells(out) == ref, cut


def test_sigkill_at_random_points_then_resume(
        reference: tuple[Path, list[tuple[float, float, str]]], tmp_path: Path) -> None:
    _, ref = reference
    out = tmp_path / "killed.csv"
    cmd = [sys.executable, "-m", "baliza", "sweep", "paper", *ARGS, "--chunk", "1",
           "--workers", "1", "--out", str(out), "--resume", "--quiet"]
    rng = random.Random(1)
    killed = 0
    log = tmp_path / "stderr.txt"
    for _ in range(8):
        with open(log, "w") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
            try:
                proc.wait(timeout=rng.uniform(1.0, 4.0))
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                killed += 1
                continue
        assert proc.returncode == 0, log.read_text()
        break
    final = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert final.returncode == 0, final.stderr
    assert killed >= 1  # the test did interrupt the sweep
    assert _cells(out) == ref


def test_resume_refuses_another_sweeps_csv(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    sweep(SweepSpec("paper", (45.0,), (900.0,)), out=out)
    other = SweepSpec("corrected", (45.0,), (900.0,))
    assert sweep_id(other) != sweep_id(SweepSpec("paper", (45.0,), (900.0,)))
    with pytest.raises(ResumeMismatch, match="another sweep"):
        sweep(other, out=out, resume=True)
    code = main(["sweep", "paper", "--d", "45", "--p", "900", "--seeds", "2", "--out", str(out),
                 "--resume", "--quiet", "--workers", "1"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("baliza sweep: error: --resume: ") and "another sweep" in err


def test_resume_refuses_a_foreign_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    out.write_text("a,b\n1,2\n")
    code = main(["sweep", "paper", "--d", "45", "--p", "900", "--out", str(out), "--resume",
                 "--quiet", "--workers", "1"])
    assert code == 2
    assert "not a sweep CSV" in capsys.readouterr().err


def test_resume_reports_kept_and_dropped(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", "paper", "--d", "45:90:2", "--p", "800:900:2", "--out", str(out),
            "--quiet", "--workers", "1"]
    assert main(argv) == 0
    lines = out.read_text().splitlines(keepends=True)
    # a duplicated row, a row that does not parse, and a torn last line
    out.write_text("".join(lines[:3]) + lines[2] + "45.0,oops\n" + lines[3][:10])
    capsys.readouterr()
    t0 = time.perf_counter()
    assert main([*argv, "--resume"]) == 0
    text = capsys.readouterr().out
    assert "resumed 2 cells" in text and "dropped 3 rows" in text, text
    assert len(_cells(out)) == 4 and time.perf_counter() - t0 < 120
