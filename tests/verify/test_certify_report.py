"""The certificate's summary: the certified edges against the verifier's p*(d)."""

from __future__ import annotations

import math

import pytest

from baliza.rules import load
from baliza.verify.certify.cells import CellVerdict, CertifyResult, CertifySpec
from baliza.verify.certify.report import summary, tightness
from baliza.verify.geometry.boundary import feasibility_boundary


def _result(cells: list[tuple[float, float, float, float, str]]) -> CertifyResult:
    spec = CertifySpec("paper", (60.0, 65.0), (780.0, 830.0))
    return CertifyResult(spec, "paper", [CellVerdict((d0, d1, p0, p1), v, "")
                                         for d0, d1, p0, p1, v in cells], 1.0, len(cells))


def test_edges_per_strip_against_p_star() -> None:
    """Two strips of d: a 5 mm cell column split at d 62.5 in its middle rows. The strip
    d 60..62.5 refuses up to 795, parks from 815 (a safe and an unknown cell between);
    d 62.5..65 refuses up to 800 and parks from 810."""
    cells = [
        (60.0, 65.0, 780.0, 795.0, "refuses"),
        (60.0, 62.5, 795.0, 805.0, "safe"), (62.5, 65.0, 795.0, 800.0, "refuses"),
        (62.5, 65.0, 800.0, 810.0, "safe"),
        (60.0, 62.5, 805.0, 815.0, "unknown"), (62.5, 65.0, 810.0, 815.0, "parks-short"),
        (60.0, 65.0, 815.0, 830.0, "parks"),
    ]
    t = tightness(_result(cells), load("paper"))
    assert [s.d for s in t.strips] == [(60.0, 62.5), (62.5, 65.0)]
    a, b = t.strips
    assert (a.refuses_to, a.parks_from) == (795.0, 815.0)
    assert (b.refuses_to, b.parks_from) == (800.0, 810.0)
    ps = feasibility_boundary(load("paper"), [60.0, 61.25, 62.5, 63.75, 65.0]).p_star
    assert a.p_star == pytest.approx((min(ps[:3]), max(ps[:3])))
    assert b.p_star == pytest.approx((min(ps[2:]), max(ps[2:])))
    assert t.band == 20.0
    assert t.parks_above == pytest.approx(max(815.0 - min(ps[:3]), 810.0 - min(ps[2:])))
    assert t.refuses_below == pytest.approx(max(max(ps[:3]) - 795.0, max(ps[2:]) - 800.0))
    text = summary(_result(cells), load("paper"))
    assert f"parks from p*(d) {t.parks_above:+.1f} mm" in text
    assert "band at most 20.0 mm wide" in text


def test_no_edge_where_a_strip_never_parks() -> None:
    """A strip whose top cell is unknown has no park edge: NaN, and said so in words."""
    cells = [(60.0, 65.0, 780.0, 800.0, "refuses"), (60.0, 65.0, 800.0, 830.0, "unknown")]
    t = tightness(_result(cells), load("paper"))
    assert t.strips[0].refuses_to == 800.0 and math.isnan(t.strips[0].parks_from)
    assert math.isnan(t.strips[0].parks_to)
    assert math.isnan(t.parks_above) and math.isnan(t.band)
    text = summary(_result(cells), load("paper"))
    assert "edge: no strip parks, refuses up to p*(d) " in text and "band" not in text
    two = [(60.0, 62.5, 780.0, 800.0, "refuses"), (60.0, 62.5, 800.0, 830.0, "parks"),
           (62.5, 65.0, 780.0, 830.0, "violated")]
    text = summary(_result(two), load("paper"))
    assert "parks in 1 of 2 strips only" in text and "refuses in 1 of 2 strips only" in text


def test_parking_run_below_a_violated_top() -> None:
    """A strip that parks from 800 but touches the kerb from 820: the parking run is
    800..820, and the summary says that not every strip parks to the top."""
    cells = [(60.0, 65.0, 780.0, 795.0, "refuses"), (60.0, 65.0, 795.0, 800.0, "safe"),
             (60.0, 65.0, 800.0, 820.0, "parks-short"), (60.0, 65.0, 820.0, 830.0, "violated")]
    t = tightness(_result(cells), load("paper"))
    (s,) = t.strips
    assert (s.refuses_to, s.parks_from, s.parks_to) == (795.0, 800.0, 820.0)
    assert t.to_top == 0 and t.band == 5.0
    assert "to the top of p in 0 of them" in summary(_result(cells), load("paper"))


def test_a_table_without_maneuver_roles_has_edges_but_no_p_star() -> None:
    """The maneuver section is optional (the certificate does not need it): without it
    the summary still gives the edges, and p*(d) is unavailable (NaN), not a crash."""
    import re
    from pathlib import Path

    from baliza.rules import bundled_tables, load_text

    text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
    text = re.sub(r"\nmaneuver:.*?\n(?=\S)", "\n", text, flags=re.S)
    assert "maneuver:" not in text
    table = load_text(text, "no-maneuver.yaml")
    cells = [(60.0, 65.0, 780.0, 800.0, "refuses"), (60.0, 65.0, 800.0, 830.0, "parks")]
    t = tightness(_result(cells), table)
    assert t.strips[0].refuses_to == 800.0 and t.strips[0].parks_from == 800.0
    assert math.isnan(t.strips[0].p_star[0]) and math.isnan(t.parks_above)
    assert "band at most 0.0 mm wide" in summary(_result(cells), table)
