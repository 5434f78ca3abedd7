"""The reach's lane environment (:class:`verify.certify.reach._Env`): each value is
computed on its first read, from the lanes as they were when it was made, and a value
written (a guard's narrowing) stays with the environment it was written to."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baliza.rules import load
from baliza.rules.interval import Interval
from baliza.verify.certify.reach import ReachConfig, _Compiled, _Lanes, _Reach


def _lanes(compass: float = 0.0) -> tuple[_Reach, _Lanes]:
    """The 12 start lanes of two ``paper`` cells, with distinct x, heading, odometer and
    register boxes per lane."""
    comp = _Compiled(load("paper"))
    r = _Reach(comp, Interval.of(np.array([60.0, 70.0]), np.array([61.0, 71.0])),
               Interval.of(np.array([900.0, 800.0]), np.array([901.0, 801.0])),
               Interval.of(np.array([240.0, 240.0]), np.array([240.0, 240.0])),
               ReachConfig(compass=compass))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lanes = r.initial()
    n = len(lanes)
    k = np.arange(n, dtype=float)
    lanes.set_iv("phi", Interval.of(0.01 * k, 0.01 * k + 0.002))
    lanes.set_iv("s", Interval.of(10.0 * k + 0.5, 10.0 * k + 2.25))
    lanes.set_iv("r_p", Interval.of(800.0 + k, 800.0 + k))
    return r, lanes


def test_values_are_those_of_the_lanes() -> None:
    """Hand-derived: registers and readings are the lanes' boxes; the heading is the
    heading box widened by the compass bound (and rounding); the odometer counts
    ``floor(s + 1e-9)``; constants are the table's, one value for every lane."""
    r, lanes = _lanes(compass=math.radians(0.5))
    env = r.env(lanes)
    assert np.array_equal(env["p"].lo, lanes.cols["r_p_lo"])
    assert np.array_equal(env["SF1"].hi, lanes.cols["b_SF1_hi"], equal_nan=True)
    c = math.radians(0.5)
    assert np.all(env["heading"].lo <= lanes.cols["phi_lo"] - c)
    assert np.all(env["heading"].hi >= lanes.cols["phi_hi"] + c)
    assert env["heading"].lo[3] == pytest.approx(0.03 - c, abs=1e-12)
    k = np.arange(len(lanes))
    assert np.array_equal(env["odometer"].lo, 10.0 * k)
    assert np.array_equal(env["odometer"].hi, 10.0 * k + 2.0)
    assert float(env["W"].lo) == load("paper").constants["W"]
    with pytest.raises(KeyError):
        env["no_such_name"]


def test_values_are_of_the_lanes_as_they_were() -> None:
    """Columns replaced after the environment was made (a move, a narrowing of the lanes)
    do not change a value read afterwards."""
    r, lanes = _lanes()
    env = r.env(lanes)
    before = lanes.cols["phi_lo"].copy()
    lanes.cols["phi_lo"] = before + 1.0
    lanes.cols["r_p_lo"] = lanes.cols["r_p_lo"] - 5.0
    assert np.allclose(env["heading"].lo, before, atol=1e-12)
    assert np.array_equal(env["p"].lo, 800.0 + np.arange(len(lanes)))


def test_a_written_value_stays_with_its_environment() -> None:
    """A narrowing written to one environment is seen neither by the one it was taken
    from nor by one taken from that before or after: the lanes that fire must not see
    the narrowing of the lanes that stay."""
    r, lanes = _lanes()
    env = r.env(lanes)
    n = len(lanes)
    fire = env.take(np.arange(0, n, 2))
    stay = env.take(np.arange(1, n, 2))
    stay["p"] = Interval.of(stay["p"].lo + 0.25, stay["p"].hi)
    stay["heading"] = Interval.of(stay["heading"].lo + 1e-4, stay["heading"].hi)
    assert np.array_equal(fire["p"].lo, 800.0 + np.arange(0, n, 2))
    assert np.array_equal(env["p"].lo, 800.0 + np.arange(n))
    later = env.take(np.arange(1, n, 2))
    assert np.array_equal(later["p"].lo, 800.0 + np.arange(1, n, 2))
    assert np.array_equal(later["heading"].lo, env["heading"].lo[1::2])
    # written to the environment a take was made from, after the take (the lanes that
    # stay are narrowed in place when none fires)
    fire2 = env.take(np.arange(0, n, 2))
    env["odometer"] = Interval.of(env["odometer"].lo + 1.0, env["odometer"].hi)
    assert np.array_equal(fire2["odometer"].lo, 10.0 * np.arange(0, n, 2))
    # one written to a copy stays there
    copy = env.copy()
    copy["p"] = Interval.of(copy["p"].lo - 1.0, copy["p"].hi)
    assert np.array_equal(env["p"].lo, 800.0 + np.arange(n))
    # takes compose: the lanes of a take of a take
    sub = fire.take(np.array([1, 2]))
    assert np.array_equal(sub["odometer"].lo, 10.0 * np.array([2, 4]))
