"""``verify.sweep`` and ``baliza sweep``: grid, classes, CSV, resume, progress, plot, Dask."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from baliza.main import main
from baliza.rules import load
from baliza.verify.sweep.batch import CLASSES
from baliza.verify.sweep.grid import (
    Progress,
    SweepSpec,
    csv_columns,
    default_ranges,
    linspace,
    local_executor,
    read_csv,
    run_chunk,
    sweep,
)

SPEC = SweepSpec("paper", (45.0, 90.0), (700.0, 900.0))


def test_default_ranges_are_section_5() -> None:
    (d_lo, d_hi, n_d), (p_lo, p_hi, n_p) = default_ranges(load("paper"))
    assert (d_lo, d_hi, n_d) == (pytest.approx(39.0), pytest.approx(104.0), 66)
    assert p_lo == pytest.approx(688.439, abs=1e-3) and p_hi == 960.0 and n_p == 100
    assert linspace(1.0, 2.0, 3) == (1.0, 1.5, 2.0)


def test_cells_are_classified_and_written(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    res = sweep(SPEC, out=out)
    rows = read_csv(out)
    assert len(rows) == 4 and res.ran == 4
    assert list(rows[0]) == csv_columns()
    by = {(float(r["d"]), float(r["p"])): r["outcome"] for r in rows}
    assert by[(45.0, 700.0)] == "refused"  # R < R_min: the start guard refuses
    assert by[(45.0, 900.0)] == "parked-short"  # the paper table ends ~4 deg off (aligned fails)
    assert all(r["outcome"] in CLASSES for r in rows)
    assert res.grid().shape == (2, 2) and (res.grid() >= 0).all()
    assert res.smallest_p(("parked-ok", "parked-short"))[0] == 900.0


def test_resume_skips_done_cells_and_finishes_an_interrupted_sweep(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"

    def dies_after_one(spec: SweepSpec, chunks: list[list[tuple[float, float]]]
                       ) -> Iterator[list[dict[str, Any]]]:
        yield run_chunk(spec, chunks[0])
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(SPEC, out=out, chunk=1, executor=dies_after_one)
    assert len(read_csv(out)) == 1  # the finished chunk is on disk
    res = sweep(SPEC, out=out, resume=True, chunk=2)
    assert res.ran == 3 and len(res.rows) == 4
    assert len(read_csv(out)) == 4
    again = sweep(SPEC, out=out, resume=True)
    assert again.ran == 0 and [r["outcome"] for r in again.rows] == [
        r["outcome"] for r in res.rows]


def test_seeds_give_rates() -> None:
    spec = SweepSpec("corrected", (65.0,), (900.0,), seeds=3, noise=True)
    (row,) = run_chunk(spec, spec.cells())
    rates = [float(row[f"rate_{c}"]) for c in CLASSES]
    assert sum(rates) == pytest.approx(1.0) and row["runs"] == 3
    assert row["outcome"] in CLASSES


def test_progress_bar_only_when_enabled() -> None:
    buf = io.StringIO()
    bar = Progress(4, True, buf)
    bar.advance(2)
    bar.advance(2)
    assert "4/4 cells" in buf.getvalue() and buf.getvalue().endswith("\n")
    quiet = io.StringIO()
    Progress(4, False, quiet).advance(4)
    assert quiet.getvalue() == ""


def test_process_pool_matches_in_process() -> None:
    a = sweep(SPEC, workers=1)
    b = sweep(SPEC, executor=local_executor(2), chunk=1)
    assert [r["outcome"] for r in a.rows] == [r["outcome"] for r in b.rows]


def test_cli_sweep_csv_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    code = main(["sweep", "paper", "--d", "45:90:2", "--p", "700:900:2", "--workers", "1",
                 "--out", str(out), "--plot", str(png), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "p_min (Eq. 1) = 688.4 mm" in text and "parked:" in text
    assert png.stat().st_size > 1000
    with open(out, newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4


@pytest.mark.parametrize("bad", [["--d", "1:2"], ["--p", "0:900:3"], ["--seeds", "0"],
                                 ["--resume"], ["--scheduler", "tcp://x:1"]])
def test_cli_sweep_rejects_bad_options(bad: list[str]) -> None:
    assert main(["sweep", "paper", "--quiet", "--workers", "1", *bad]) == 2


def test_dask_local_cluster_matches_local() -> None:
    pytest.importorskip("distributed")
    from baliza.verify.sweep.executors import dask_executor

    local = sweep(SPEC, workers=1)
    dask = sweep(SPEC, executor=dask_executor(workers=1, processes=False), chunk=2)
    assert [r["outcome"] for r in dask.rows] == [r["outcome"] for r in local.rows]
    assert [r["d"] for r in dask.rows] == [r["d"] for r in local.rows]


def test_an_edited_table_file_is_loaded_anew(tmp_path: Path) -> None:
    """The sweep's table cache is keyed by the file's text, not its name: a sweep in
    the same process after an edit runs the edited table."""
    from baliza.rules import bundled_tables
    from baliza.verify.sweep.grid import _table

    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    path = tmp_path / "mine.yaml"
    path.write_text(text, encoding="utf-8")
    first = _table(str(path))
    assert _table(str(path)) is first
    path.write_text(text.replace("steer: -atan(l / R)", "steer: atan(l / R)", 1),
                    encoding="utf-8")
    edited = _table(str(path))
    assert edited is not first
    assert str(edited.state("ARC1").outputs["steer"]) != str(first.state("ARC1").outputs["steer"])
