"""The SVG state diagram: well-formed, complete, escaped, A4-sized."""

from __future__ import annotations

from xml.etree import ElementTree as ET

import pytest

from baliza.fsm.diagram_svg import ranks, to_svg, wrap
from baliza.rules import load


@pytest.mark.parametrize("name", ["paper", "paper-full-lock", "corrected"])
def test_every_state_and_transition_is_drawn(name: str) -> None:
    table = load(name)
    svg = to_svg(table)
    root = ET.fromstring(svg)
    texts = " ".join(t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text"))
    for s in table.states:
        assert s.name in texts
    for t in table.transitions:
        assert t.id in texts
        first = wrap(f"when {t.guard}")[0]
        assert first in texts  # the guard as loaded, never a hand-written copy
    width = float(root.get("width") or 0)
    assert 300 < width <= 1000  # scales to an A4 column without unreadable text
    assert root.get("role") == "img" and root.find("{http://www.w3.org/2000/svg}title") is not None


def test_paper_is_one_column() -> None:
    table = load("paper")
    r = ranks(table)
    assert [r[s.name] for s in table.states] == list(range(len(table.states)))


def test_text_is_escaped() -> None:
    svg = to_svg(load("paper"), title='<script>alert("x")</script>')
    assert "<script>" not in svg and "&lt;script&gt;" in svg
    assert "SF1 &lt;= d_min + W" in svg
    ET.fromstring(svg)
