"""``baliza verify`` on tables whose arcs cannot be drawn gives verdicts, not a GEOS crash.

Flipping the sign of ARC2's steering in ``paper.yaml`` (or steering 0 in an arc)
makes the ideal arc 2 undefined: ``r2 = inf``, the tangent heading ``gamma = nan``.
The clearance obligation's float replay accepts such a witness (``FloatModel.clear``
reports ``"error"``), and its message then swept the body along the NaN path:
``shapely.errors.GEOSException: Points of LinearRing do not form a closed
linestring`` (exit 4). The cause is in ``verify/geometry/clearance.py`` (the
violation message) and ``verify/geometry/plane.py`` (``sweep`` takes a NaN path),
not in ``sim``: the simulator's swept polygons of the same table are fine (its
closed-loop search finds the collision).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import load

ROOT = Path(__file__).resolve().parents[2]


def _variant(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = (ROOT / "rules" / "tables" / "paper.yaml").read_text(encoding="utf-8")
    assert text.count(old) == 1
    f = tmp_path / f"{name}.yaml"
    f.write_text(text.replace(old, new), encoding="utf-8")
    return f


def test_flipped_arc2_gives_verdicts(tmp_path: Path) -> None:
    from baliza.verify.geometry import geometry_results

    f = _variant(tmp_path, "flip-arc2", "    steer: atan(l / R)\n", "    steer: -atan(l / R)\n")
    results = {r.id: r for r in geometry_results(load(str(f)), replay=False)}
    kerb = results["geometry.clear.kerb.arc1"]
    assert kerb.verdict.name == "VIOLATED"
    assert "not defined" in kerb.message and "nan" not in kerb.message
    assert results["geometry.tangent"].verdict.name == "VIOLATED"


def test_sweep_refuses_an_undefined_path() -> None:
    from baliza.verify.geometry import plane

    lay = plane.Layout(W=260.0, L=480.0, b=65.0, d=39.25, p=778.0, kerb_gap=50.0,
                       x_front=-65.0)
    with pytest.raises(ValueError, match="not defined"):
        plane.sweep(lay, plane.Path(580.48, math.inf, math.nan, 778.0), 1, "kerb")


@pytest.mark.slow
def test_cli_verify_flipped_arc2_is_not_an_internal_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = _variant(tmp_path, "flip-arc2", "    steer: atan(l / R)\n", "    steer: -atan(l / R)\n")
    assert main(["verify", str(f)]) == 1
    captured = capsys.readouterr()
    assert "internal error" not in captured.err and "geometry.tangent" in captured.out
