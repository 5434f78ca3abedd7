"""Search-space files and the fault menu are total: a located error or a correct space."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import Table, load
from baliza.verify.closedloop.space import (
    FAULT_MENU,
    Interval,
    SpaceError,
    fault_template,
    load_space,
    parse_range_option,
    preset_space,
)


@pytest.fixture(scope="module")
def corrected() -> Table:
    return load("corrected")


def _err(tmp_path: Path, name: str, text: str, table: Table) -> str:
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    with pytest.raises(SpaceError) as err:
        load_space(f, table)
    msg = str(err.value)
    assert msg.startswith(str(f)), msg
    assert len(msg) < 400, msg  # a huge number is not echoed whole
    return msg[len(str(f)):]


@pytest.mark.parametrize("depth", [41, 400, 100_000])
@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_deep_nesting_is_a_located_error(tmp_path: Path, corrected: Table, depth: int,
                                         suffix: str) -> None:
    text = ('{"p": ' if suffix == ".json" else "p: ") + "[" * depth + "]" * depth
    text += "}" if suffix == ".json" else "\n"
    msg = _err(tmp_path, "deep" + suffix, text, corrected)
    assert msg.startswith(":1:") and "nested" in msg


@pytest.mark.parametrize(
    ("name", "text", "where", "needle"),
    [
        ("inf.json", '{"p": [Infinity, 900]}', ":1:8:", "not finite"),
        ("nan.json", '{"d": [40, 60],\n "p": [800, NaN]}', ":2:13:", "p[1]: nan is not finite"),
        ("big.json", '{"p": [1' + "0" * 320 + ", 900]}", ":1:8:", "too large"),
        ("huge.json", '{"p": [' + "9" * 5000 + ", 900]}", ":1:8:", "too long"),
        ("seed.json", '{"seed": [0, 99999999999999]}', ":1:10:", "seed range"),
        ("inf.yaml", "p: [.inf, 900]\n", ":1:5:", "finite"),
        ("e999.yaml", "p: [700, 1.0e+999]\n", ":1:10:", "finite"),
        ("huge.yaml", "p: [" + "9" * 5000 + ", 900]\n", ":1:5:", "too large"),
        ("three.yaml", "d: [40, 60]\np: [1, 2, 3]\n", ":2:4:", "expected [lo, hi], got 3"),
        ("expr.yaml", "p: [p_min, 2 * L * 1e308]\n", ":1:12:", "not finite"),
        ("fault.yaml", "preset: faults\nfaults: [heading-bias, SF1:stuck=3]\n", ":2:24:",
         "write 'SF1:stuck'"),
        ("fault.json", '{"faults": ["dropout",\n  "metor"]}', ":2:3:", "unknown fault 'metor'"),
        ("nested.yaml", "faults: [[dropout]]\n", ":1:9:", "expected fault names"),
        ("dup.yaml", "faults: [dropout, bias, beam-bias]\n", ":1:9:", "listed twice"),
        ("key.yaml", "d: [40, 60]\nkerbgap: [30, 60]\n", ":2:10:", "unknown dimension"),
    ],
)
def test_bad_values_are_located(tmp_path: Path, corrected: Table, name: str, text: str,
                                where: str, needle: str) -> None:
    msg = _err(tmp_path, name, text, corrected)
    assert msg.startswith(where) and needle in msg, msg


def test_the_faults_preset_menu_is_the_old_menu_in_the_new_vocabulary() -> None:
    deg = math.pi / 180
    old = [("dropout", ("SF1", "SR1", "SF3", "SR3"), None),
           ("stuck", ("SF1", "SR1", "SF3", "SR3"), Interval(20.0, 4000.0)),
           ("spike", ("SF1", "SR1", "SF3", "SR3"), Interval(0.0, 0.2)),
           ("bias", ("SF1", "SR1", "SF3", "SR3"), Interval(-30.0, 30.0)),
           ("bias", ("heading",), Interval(-3 * deg, 3 * deg)),
           ("latency", ("SF1", "SR1", "SR3", "heading"), Interval(0.0, 0.5)),
           ("drift", ("odometer",), Interval(-20.0, 20.0))]
    assert [(t.kind, t.sensors, t.value) for t in FAULT_MENU.values()] == old
    assert list(FAULT_MENU) == ["dropout", "stuck", "spike", "bias", "heading:bias", "latency",
                                "odometer:drift"]


def test_old_and_new_fault_names_give_the_same_space(tmp_path: Path, corrected: Table) -> None:
    f_old, f_new = tmp_path / "old.yaml", tmp_path / "new.yaml"
    f_old.write_text("faults: [beam-bias, heading-bias, odometer-drift]\n")
    f_new.write_text("faults: [bias, 'heading:bias', 'odometer:drift']\n")
    a, b = load_space(f_old, corrected), load_space(f_new, corrected)
    assert a == b and a.faults == ("bias", "heading:bias", "odometer:drift")
    assert a.decode([0.5] * a.n_unit) == b.decode([0.5] * b.n_unit)
    wide = preset_space("wide", corrected)
    key, value = parse_range_option("faults=SR*:stuck,heading:latency")
    sp = wide.with_ranges({key: value}, corrected)
    assert sp.faults == ("SR*:stuck", "heading:latency") and sp.n_faults == 1
    assert fault_template("SR*:stuck").sensors == ("SR1", "SR2", "SR3")
    # a generated spec is a --fault spec
    from baliza.sim import FaultSet

    specs = sp.decode([0.9] * sp.n_unit)["faults"]
    assert specs and len(FaultSet.parse(list(specs))) == 1


def test_cli_reports_the_location_and_exits_2(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "space.json"
    f.write_text('{"p": ' + "[" * 400 + "]" * 400 + "}")
    assert main(["search", "corrected", "--space", str(f), "--budget", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"baliza search: error: {f}:1:") and "nested" in err
    f.write_text('{"faults": ["SF1:bais"]}')
    assert main(["search", "corrected", "--space", str(f), "--budget", "1"]) == 2
    assert "did you mean 'bias'?" in capsys.readouterr().err


def test_search_help_lists_the_fault_vocabulary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["search", "--help"]) == 0
    out = capsys.readouterr().out
    for word in ("SENSOR:KIND[=VALUE][@T0-T1]", "dropout", "stuck", "spike", "bias", "drift",
                 "latency", "heading-bias = heading:bias", "stopped by the time limit"):
        assert word in out, word
