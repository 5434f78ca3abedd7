"""Witnesses under max_step: far jumps that z3 likes are shrunk before they are
realised (:func:`verify.solver.replay.shrink_jumps`), and the length of a
realisation is known before it is built (:func:`realisation_ticks`, a lower bound)."""

from __future__ import annotations

import math
import random
from typing import Any

from baliza.rules import load
from baliza.verify.results import Verdict
from baliza.verify.solver.options import Options
from baliza.verify.solver.replay import (
    MAX_REALISED,
    realisation_ticks,
    realise,
    replay,
    shrink_jumps,
    violates_assumptions,
)


def test_the_second_arc_of_corrected_fires_on_a_realised_trace(report_of: Any) -> None:
    # z3's shortest model drives the odometer to -999999 mm (the end of its range) in
    # one tick; realised as it is that takes 20000 ticks. Shrunk, about 40.
    table = load("corrected")
    r = next(x for x in report_of("corrected").results if x.id == "guard.fires.S4.parallel")
    assert r.verdict is Verdict.PROVED, r.message
    rows = r.witness["trace"]
    assert len(rows) < 100
    inputs = [row["inputs"] for row in rows]
    assert violates_assumptions(table, Options(), inputs) is None
    again, err = replay(table, inputs)
    assert err is None
    assert [x["transition"] for x in again] == [x["transition"] for x in rows]
    assert again[-1]["transition"] == "S4.parallel"


def test_shrinking_keeps_the_judgement_and_pulls_each_jump_back() -> None:
    table = load("paper")
    x = {**{i.name: float(i.lo) for i in table.inputs}, "odometer": 0.0}
    seq = [x, {**x, "odometer": 900000.0}, {**x, "odometer": -900000.0}]

    def ok(s: Any) -> bool:
        return s[1]["odometer"] >= 700.0 and s[2]["odometer"] <= -300.0

    got = shrink_jumps(table, seq, ok)
    assert got is not None and ok(got)
    assert 700.0 <= got[1]["odometer"] < 1400.0
    # halved from the shrunk reading before it: within twice the distance needed
    assert got[1]["odometer"] - 2 * (got[1]["odometer"] + 300.0) < got[2]["odometer"] <= -300.0
    # nothing to shrink: within max_step already
    assert shrink_jumps(table, [x, {**x, "odometer": 40.0}], lambda s: True) is None
    # a judgement that fails at once leaves the sequence as it was
    assert shrink_jumps(table, seq, lambda s: s[1]["odometer"] > 800000.0
                        and s[2]["odometer"] < -800000.0) is None


def test_realisation_length_bounds_the_realised_sequence_length() -> None:
    table = load("paper")
    rng = random.Random(5)
    base = {i.name: float(i.lo) for i in table.inputs}
    for _ in range(200):
        seq = []
        for _ in range(rng.randint(1, 6)):
            row = dict(base)
            row["odometer"] = rng.choice([math.nan, rng.uniform(-3000.0, 3000.0)])
            row["heading"] = rng.uniform(-math.pi, math.pi)
            seq.append(row)
        n = realisation_ticks(table, seq)
        got = realise(table, seq, 0)
        if got is None:
            assert n == len(seq) or n >= MAX_REALISED
        else:
            assert len(seq) < n <= len(got[0])
            assert violates_assumptions(table, Options(), got[0]) is None
