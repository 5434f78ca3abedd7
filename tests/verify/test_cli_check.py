"""``baliza check`` / ``baliza verify``: formats, output file, exit codes 0/1/2/3."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from baliza.main import main

DEFECTS = Path(__file__).parent.parent / "data" / "defects"


#: = conftest.TEST_RLIMIT: with it (and the default options) ``shared_checks`` reuses
#: the session's analyses (the default budget is covered by test_determinism.py)
RLIMIT = ("--rlimit", "3000000")


def test_check_paper_json(capsys: pytest.CaptureFixture[str], shared_checks: None) -> None:
    assert main(["check", "paper", "--format", "json", *RLIMIT]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "violated"
    assert [r["id"] for r in data["results"] if r["verdict"] == "violated"
            and r["severity"] == "error"] == ["liveness.stuck.ARC1"]
    assert main(["check", "corrected", "--format", "json", *RLIMIT]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "proved"


def test_check_defect_exit_1(tmp_path: Path, shared_checks: None) -> None:
    out = tmp_path / "r.sarif"
    assert main(["check", str(DEFECTS / "steer_beyond.yaml"), "--format", "sarif",
                 *RLIMIT, "--output", str(out)]) == 1
    assert json.loads(out.read_text())["version"] == "2.1.0"


def test_check_invalid_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("table: x\n")
    assert main(["check", str(bad)]) == 2
    assert main(["check", "paper", "--depth", "0"]) == 2
    assert main(["check", "no-such-table"]) == 2


def test_check_inconclusive_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    # the violation needs 5 ticks; with 2 the induction fails and BMC finds nothing
    rc = main(["check", str(DEFECTS / "steer_beyond.yaml"), "--depth", "2", "--induction", "2",
               "--format", "json", *RLIMIT])
    assert rc == 3
    data = json.loads(capsys.readouterr().out)
    r = next(r for r in data["results"] if r["id"] == "invariant.steer-limit")
    assert r["verdict"] == "unknown" and "within 2 ticks" in r["message"]
