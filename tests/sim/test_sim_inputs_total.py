"""Scenario files and fault specs are total: a clear, located error or a correct result.

Deep nesting, non-finite and huge numbers, fault specs in scenario files, and the one
fault vocabulary of :mod:`sim.faults` (``--fault``, scenario files, search spaces).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from baliza.sim import FaultSet, FaultSpecError, ScenarioError, load_scenario, parse_fault
from baliza.sim.faults import (
    FAULT_KINDS,
    KINDS,
    SEARCH_ALIASES,
    describe_faults,
    describe_search_faults,
    search_fault,
)
from baliza.sim.scenario import MAX_DEPTH, read_scenario, read_scenario_text

PAPER = "paper: {d: 65, p: 900}\n"


def _err(text: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as err:
        read_scenario_text(text, file="s.yaml")
    assert str(err.value).startswith("s.yaml:"), str(err.value)
    return err.value


# -- nesting and numbers -----------------------------------------------------------------


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 400, 100_000])
def test_deep_nesting_is_refused_where_it_starts(depth: int) -> None:
    e = _err(PAPER + "add: " + "[" * depth + "]" * depth + "\n")
    assert "nested more than" in e.message
    # the first bracket too deep (the document's own map is level 1)
    assert (e.line, e.col) == (2, 5 + MAX_DEPTH)


@pytest.mark.parametrize(
    ("text", "line", "col", "needle"),
    [
        ("paper: {d: .inf, p: 900}\n", 1, 9, "paper.d must be a finite number"),
        ("paper: {d: 65, p: .nan}\n", 1, 16, "paper.p must be a finite number"),
        ("paper: {d: 65, p: 1e999}\n", 1, 16, "finite"),
        (PAPER + "start: {x: -1e999, y: 0}\n", 2, 9, "start.x must be a finite number"),
        (PAPER + "start: {x: 1" + "0" * 399 + ", y: 0}\n", 2, 9, "start.x must be a finite"),
        (PAPER + "start: {x: " + "9" * 5000 + ", y: 0}\n", 2, 12, "too long"),
        (PAPER + "start: {x: 0, y: 0, heading: 1e999 deg}\n", 2, 21, "finite angle"),
        (PAPER + "vehicle: {W: .inf}\n", 2, 11, "vehicle.W must be a finite number"),
        (PAPER + "add: [{name: c, type: circle, x: 0, y: -900, r: -.inf}]\n", 2, 46, "finite"),
        (PAPER + "add: [{name: w, type: polygon, points: [[0, 0], [1, .nan], [2, 2]]}]\n",
         2, 49, "pair of finite numbers"),
        (PAPER + "faults: [SF1:bias=1e999]\n", 2, 10, "not finite"),
        (PAPER + "faults: ['SR3:stuck=5@1e999']\n", 2, 10, "finite"),
    ],
)
def test_non_finite_and_huge_numbers_are_refused_with_a_location(
        text: str, line: int, col: int, needle: str) -> None:
    e = _err(text)
    assert needle in e.message and (e.line, e.col) == (line, col), str(e)
    assert len(str(e)) < 300  # a 5000-digit number is not echoed


def test_paper_errors_have_one_location() -> None:
    # the number check used to run inside the World.paper guard: "s.yaml:1:1: s.yaml:1:9: ..."
    e = _err("paper: {d: .inf, p: 900}\n")
    assert str(e).count("s.yaml") == 1


def test_non_utf8_scenario_names_the_line(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_bytes(b"paper: {d: 65, p: 900}\n# caf\xe9\n")
    with pytest.raises(ScenarioError, match="not UTF-8") as err:
        load_scenario(f)
    assert err.value.line == 2


# -- faults in scenario files ----------------------------------------------------------


def test_scenario_faults_are_read_and_checked(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(PAPER + "faults:\n  - SF1:dropout@2-3.5\n  - 'heading:bias=2deg'\n")
    sc = read_scenario(f)
    assert sc.faults == ("SF1:dropout@2-3.5", "heading:bias=2deg")
    assert len(FaultSet.parse(list(sc.faults))) == 2
    assert read_scenario_text(PAPER + "faults: SR3:stuck=150@4-6\n").faults == (
        "SR3:stuck=150@4-6",)
    assert read_scenario_text(PAPER).faults == ()
    # load_scenario returns only a world: it refuses to drop the faults silently
    with pytest.raises(ScenarioError, match="read_scenario"):
        load_scenario(f)


@pytest.mark.parametrize(
    ("text", "line", "col", "needle"),
    [
        (PAPER + "faults:\n  - SF1:dropout\n  - heading-bias=2deg\n", 4, 5,
         "did you mean 'heading:bias=2deg'?"),
        (PAPER + "faults: [SF1:dropuot]\n", 2, 10, "did you mean 'dropout'"),
        (PAPER + "faults: [3]\n", 2, 10, "must be a fault spec string"),
        (PAPER + "faults: {a: 1}\n", 2, 1, "must be a list of fault specs"),
        (PAPER + "faults: [[SF1:dropout]]\n", 2, 10, "must be a fault spec string"),
    ],
)
def test_bad_scenario_faults(text: str, line: int, col: int, needle: str) -> None:
    e = _err(text)
    assert needle in e.message and (e.line, e.col) == (line, col), str(e)


# -- one vocabulary --------------------------------------------------------------------


def test_spec_values_must_be_finite() -> None:
    for spec in ("SF1:bias=1e999", "heading:stuck=-1e400deg", "SR1:latency=1e999ms",
                 "odometer:drift=1e308m/s"):
        with pytest.raises(FaultSpecError, match="not finite"):
            parse_fault(spec)


@pytest.mark.parametrize(
    ("spec", "hint"),
    [
        ("heading-bias=2deg@1-3", "did you mean 'heading:bias=2deg@1-3'?"),
        ("odometer-drift=5", "did you mean 'odometer:drift=5'?"),
        ("dropout@2-3", "did you mean 'SF1:dropout@2-3'"),
        ("SF1:dropuot", "did you mean 'dropout'?"),
        ("SF9:dropout", "did you mean 'SF3'?"),
    ],
)
def test_did_you_mean(spec: str, hint: str) -> None:
    with pytest.raises(FaultSpecError, match=hint.replace("?", r"\?").replace("*", r"\*")):
        parse_fault(spec)


def test_search_names_are_the_spec_vocabulary() -> None:
    # every kind is a search fault on its default sensors, with its range
    for name, kind in FAULT_KINDS.items():
        sf = search_fault(name)
        assert sf.kind == name and sf.sensors == kind.search_sensors
        assert (sf.value_range is None) == (kind.value == "none")
    # the older names still work, as aliases of SENSOR:KIND names
    assert search_fault("heading-bias") == search_fault("heading:bias")
    assert search_fault("odometer-drift") == search_fault("odometer:drift")
    assert search_fault("beam-bias") == search_fault("bias")
    assert set(SEARCH_ALIASES) == {"beam-bias", "heading-bias", "odometer-drift"}
    assert search_fault("SR*:stuck").sensors == ("SR1", "SR2", "SR3")
    lo, hi = search_fault("heading:bias").value_range or (0, 0)
    assert (lo, hi) == pytest.approx((-math.radians(3), math.radians(3)))


def test_generated_search_specs_parse_with_the_units_of_the_sensor() -> None:
    for name in (*KINDS, "heading:bias", "heading:stuck", "SR*:latency", "odometer:drift"):
        sf = search_fault(name)
        for sensor in sf.sensors:
            value = None if sf.value_range is None else sf.value_range[1]
            body = sf.kind if value is None else f"{sf.kind}={value!r}"
            (fault,) = parse_fault(f"{sensor}:{body}@1-2")
            assert fault.kind == sf.kind and fault.value == pytest.approx(value)


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("meteor", "unknown fault 'meteor'"),
        ("bais", "did you mean 'bias'?"),
        ("SF1:stuck=100", "the search draws the value and the window (write 'SF1:stuck')"),
        ("SF1:dropout@2-3", "write 'SF1:dropout'"),
        ("*:bias", "different units"),
        ("odometer:stuck", "no search range for odometer"),
        ("XX:dropout", "unknown sensor"),
    ],
)
def test_bad_search_faults(name: str, needle: str) -> None:
    with pytest.raises(FaultSpecError) as err:
        search_fault(name)
    assert needle in err.value.reason


def test_help_texts_list_every_kind_and_alias() -> None:
    text = describe_faults()
    for kind in KINDS:
        assert f"  {kind}" in text
    assert "SENSOR:KIND[=VALUE][@T0-T1]" in text and "deg" in text and "ms" in text
    search = describe_search_faults()
    for name in (*KINDS, *SEARCH_ALIASES):
        assert name in search
    assert all(len(line) <= 79 for line in (text + "\n" + search).splitlines())
