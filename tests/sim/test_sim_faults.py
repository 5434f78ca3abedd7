"""Fault specs and their effect on readings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baliza.sim import Fault, FaultInjector, FaultSet, FaultSpecError, parse_fault


def clean(sf1: float = 500.0, heading: float = 0.0) -> dict[str, float]:
    return {"SF1": sf1, "SF2": 600.0, "SF3": 700.0, "SR1": 500.0, "SR2": 600.0, "SR3": 300.0,
            "heading": heading, "odometer": 100.0}


def inj(*specs: str, seed: int = 0) -> FaultInjector:
    return FaultInjector(FaultSet.parse(list(specs)), np.random.default_rng(seed))


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("SF1:dropout@2.0-3.5", Fault("SF1", "dropout", None, 2.0, 3.5)),
        ("SR3:stuck=150@4-6", Fault("SR3", "stuck", 150.0, 4.0, 6.0)),
        ("heading:bias=2deg@0-", Fault("heading", "bias", math.radians(2), 0.0, math.inf)),
        ("SF3:spike=0.05", Fault("SF3", "spike", 0.05)),
        ("SR1:latency=0.3", Fault("SR1", "latency", 0.3)),
        ("SR1:latency=300ms@1", Fault("SR1", "latency", 0.3, 1.0)),
        ("heading:nan@-2.5", Fault("heading", "dropout", None, 0.0, 2.5)),
        ("odometer:drift=5mm/s@1s-2s", Fault("odometer", "drift", 5.0, 1.0, 2.0)),
        ("SF2:bias=-1.5cm", Fault("SF2", "bias", -15.0)),
        ("SF1:spike=5%", Fault("SF1", "spike", 0.05)),
        ("SR2:stuck", Fault("SR2", "stuck", None)),
    ],
)
def test_parse(spec: str, expected: Fault) -> None:
    (f,) = parse_fault(spec)
    assert (f.sensor, f.kind, f.t0, f.t1) == (expected.sensor, expected.kind, expected.t0,
                                              expected.t1)
    assert f.value == pytest.approx(expected.value)


def test_groups_and_lists() -> None:
    fs = FaultSet.parse("SF*:dropout@1-2; SR3:bias=5")
    assert [f.sensor for f in fs.faults] == ["SF1", "SF2", "SF3", "SR3"]
    assert len(FaultSet.parse(None)) == 0 and not FaultSet.parse([])


@pytest.mark.parametrize(
    ("spec", "reason"),
    [
        ("SF1", "expected SENSOR:KIND"),
        ("XX:dropout", "unknown sensor"),
        ("SF1:melt", "unknown fault kind"),
        ("SF1:bias", "needs a value"),
        ("SF1:bias=2deg", "not valid for SF1"),
        ("heading:bias=3mm", "not valid for heading"),
        ("SF1:dropout=1", "takes no value"),
        ("SF1:spike=1.5", "not in [0, 1]"),
        ("SF1:latency=-1", "must be >= 0"),
        ("SF1:dropout@3-2", "must be after"),
        ("SF1:dropout@x", "cannot read window"),
        ("SF1:bias=abc", "cannot read value"),
        ("SF1:bias=1/s", "only meaningful for drift"),
    ],
)
def test_bad_specs(spec: str, reason: str) -> None:
    with pytest.raises(FaultSpecError, match=None) as err:
        parse_fault(spec)
    assert reason in str(err.value)
    assert spec in str(err.value)


def test_dropout_window() -> None:
    f = inj("SF1:dropout@2.0-3.5")
    assert f.apply(clean(), 1.99)["SF1"] == 500.0
    assert math.isnan(f.apply(clean(), 2.0)["SF1"])
    assert math.isnan(f.apply(clean(), 3.49)["SF1"])
    assert f.apply(clean(), 3.5)["SF1"] == 500.0
    assert f.apply(clean(), 3.0)["SF2"] == 600.0


def test_stuck_value_and_hold() -> None:
    f = inj("SR3:stuck=150@4-6")
    assert f.apply(clean(), 5.0)["SR3"] == 150.0
    assert f.apply(clean(), 6.0)["SR3"] == 300.0
    f = inj("SF1:stuck@1-")
    assert f.apply(clean(sf1=300.0), 0.5)["SF1"] == 300.0
    assert f.apply(clean(sf1=400.0), 1.0)["SF1"] == 400.0
    assert f.apply(clean(sf1=800.0), 2.0)["SF1"] == 400.0  # held at its value at window start


def test_bias_drift_and_wrap() -> None:
    f = inj("heading:bias=2deg@0-", "SF1:drift=10@1-")
    r = f.apply(clean(heading=math.pi - math.radians(1)), 3.0)
    assert r["heading"] == pytest.approx(-math.pi + math.radians(1))  # wrapped
    assert r["SF1"] == pytest.approx(500.0 + 10 * 2.0)
    # beams stay inside the laser range
    assert inj("SF1:bias=10m").apply(clean(), 0.0)["SF1"] == 4000.0


def test_latency() -> None:
    f = inj("SR1:latency=0.3")
    out = [f.apply(clean(sf1=0.0) | {"SR1": 100.0 + k}, k * 0.1)["SR1"] for k in range(10)]
    assert all(math.isnan(v) for v in out[:3])
    assert out[3:] == pytest.approx([100.0 + k for k in range(7)])


def test_spike_rate_and_seed() -> None:
    def run(seed: int) -> list[float]:
        f = inj("SF3:spike=0.05", seed=seed)
        return [f.apply(clean(), k * 0.02)["SF3"] for k in range(4000)]

    a = np.array(run(1))
    assert np.array_equal(a, np.array(run(1)))
    rate = float(np.mean(a != 700.0))
    assert rate == pytest.approx(0.05, abs=0.012)
    assert np.all((a >= 20) & (a <= 4000))


def test_compass_nan() -> None:
    f = inj("heading:nan@1-2")
    assert math.isnan(f.apply(clean(), 1.5)["heading"])
    assert f.apply(clean(), 2.5)["heading"] == 0.0
