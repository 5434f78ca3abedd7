"""The machine of a table as a self-contained SVG drawing (no Graphviz, no fonts to load).

Layout (top to bottom, sized to stay readable when scaled to an A4 page):

* states are ranked by the longest path from the initial state over the edges
  that are not back edges of a depth-first search (a cycle back to ``SEARCH``
  does not push ``SEARCH`` down); states of one rank sit side by side;
* an edge to the next rank is a straight arrow, its label (``priority. id`` and
  the guard, wrapped) to the right of it, in the gap between the ranks;
* every other edge (back, self, skipping ranks) leaves its source on the right,
  runs down or up a lane of its own right of everything else and enters its
  target from the right; its label stands right of all lanes, at the height of
  the lane's middle, joined to the lane by a dotted leader.

Every name and guard is XML-escaped: a table is untrusted input.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import escape

from baliza.rules.model import Table, Transition

#: node box [px]
NODE_W, NODE_H = 176, 50
#: approximate advance of one character of the label font [px]
CHAR_W = 6.1
#: line height of edge labels [px]
LINE_H = 13
#: characters per guard line
WRAP = 44


def wrap(text: str, width: int = WRAP) -> list[str]:
    """``text`` broken at spaces into lines of at most ``width`` characters (longer
    words stay whole).

    >>> wrap("SF1 <= d_min + W and odometer - x_gap >= p_min", 20)
    ['SF1 <= d_min + W and', 'odometer - x_gap >=', 'p_min']
    """
    lines: list[str] = []
    cur = ""
    for word in text.split():
        if cur and len(cur) + 1 + len(word) > width:
            lines.append(cur)
            cur = word
        else:
            cur = f"{cur} {word}" if cur else word
    if cur:
        lines.append(cur)
    return lines or [""]


def ranks(table: Table) -> dict[str, int]:
    """Rank of every state: the longest path from the initial state over the edges
    that are not back edges of a depth-first search from it (in file order)."""
    names = [s.name for s in table.states]
    succ: dict[str, list[str]] = {n: [] for n in names}
    for t in table.transitions:
        if t.target not in succ[t.source]:
            succ[t.source].append(t.target)
    colour: dict[str, int] = {}
    back: set[tuple[str, str]] = set()
    order: list[str] = []

    def dfs(u: str) -> None:
        stack = [(u, iter(succ[u]))]
        colour[u] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[node] = 2
                order.append(node)
                stack.pop()
            elif colour.get(nxt, 0) == 1:
                back.add((node, nxt))
            elif colour.get(nxt, 0) == 0:
                colour[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))

    for root in [table.initial.name, *names]:
        if root not in colour:
            dfs(root)
    rank = {n: 0 for n in names}
    for u in reversed(order):  # topological order of the forward edges
        for v in succ[u]:
            if (u, v) not in back and u != v:
                rank[v] = max(rank[v], rank[u] + 1)
    return rank


@dataclass
class _Edge:
    t: Transition
    label: list[str]
    priority: int


def _label(table: Table, t: Transition) -> tuple[int, list[str]]:
    prio = table.outgoing(t.source).index(t) + 1
    return prio, [f"{prio}. {t.id}", *wrap(f"when {t.guard}")]


def _text(x: float, y: float, s: str, cls: str = "", anchor: str = "start") -> str:
    c = f' class="{cls}"' if cls else ""
    a = f' text-anchor="{anchor}"' if anchor != "start" else ""
    return f'<text x="{x:.1f}" y="{y:.1f}"{c}{a}>{escape(s)}</text>'


def _width(lines: list[str]) -> float:
    return max(len(s) for s in lines) * CHAR_W + 8


def to_svg(table: Table, title: str | None = None) -> str:
    """The machine of ``table`` as an SVG document (see the module docstring).

    Examples
    --------
    >>> from baliza.rules import load
    >>> svg = to_svg(load("paper"))
    >>> svg.startswith("<svg") and "S1.gap-start" in svg and "SF1 &gt; d_min + W" in svg
    True
    """
    rank = ranks(table)
    n_ranks = max(rank.values()) + 1
    by_rank: list[list[str]] = [[] for _ in range(n_ranks)]
    for s in table.states:
        by_rank[rank[s.name]].append(s.name)
    near: list[_Edge] = []
    far: list[_Edge] = []
    for t in table.transitions:
        prio, label = _label(table, t)
        e = _Edge(t, label, prio)
        (near if rank[t.target] == rank[t.source] + 1 else far).append(e)
    col_w = NODE_W + max([_width(e.label) for e in near] + [0]) + 30
    widest = max(len(r) for r in by_rank)
    left = 16.0
    # vertical gaps sized to the labels of the near edges in them
    gaps = []
    for r in range(n_ranks - 1):
        lines = [len(e.label) for e in near if rank[e.t.source] == r]
        stacked = sum(lines) + 2 * max(0, len(lines) - 1) if len(lines) > 1 else \
            (lines[0] if lines else 0)
        gaps.append(max(44.0, stacked * LINE_H + 18))
    top = 40.0
    ys = []
    y = top
    for r in range(n_ranks):
        ys.append(y)
        y += NODE_H + (gaps[r] if r < n_ranks - 1 else 0)
    height_nodes = y
    pos: dict[str, tuple[float, float]] = {}  # top-left corner
    for r, row in enumerate(by_rank):
        off = (widest - len(row)) * col_w / 2
        for i, name in enumerate(row):
            pos[name] = (left + off + i * col_w, ys[r])
    content_right = left + widest * col_w
    parts: list[str] = []
    # near edges
    pair_count: dict[tuple[str, str], int] = {}
    for e in near:
        key = (e.t.source, e.t.target)
        pair_count[key] = pair_count.get(key, 0) + 1
    pair_seen: dict[tuple[str, str], int] = {}
    label_y: dict[str, float] = {}
    for e in near:
        sx, sy = pos[e.t.source]
        tx, ty = pos[e.t.target]
        key = (e.t.source, e.t.target)
        k = pair_seen.get(key, 0)
        pair_seen[key] = k + 1
        dx = (k - (pair_count[key] - 1) / 2) * 14
        x1, y1 = sx + NODE_W / 2 + dx, sy + NODE_H
        x2, y2 = tx + NODE_W / 2 + dx, ty
        parts.append(f'<path class="edge" d="M{x1:.1f},{y1:.1f} L{x2:.1f},{y2:.1f}" '
                     'marker-end="url(#baliza-arrow)"/>')
        ly = label_y.get(e.t.source, y1 + 12)
        # right of the rightmost of the parallel edges of this pair
        lx = max(sx, tx) + NODE_W / 2 + (pair_count[key] - 1) * 7 + 8
        for j, line in enumerate(e.label):
            parts.append(_text(lx, ly + j * LINE_H, line, "lid" if j == 0 else "lg"))
        label_y[e.t.source] = ly + len(e.label) * LINE_H + 2 * LINE_H / 2
    # far edges: a lane each, right of everything
    lane0 = content_right + 10
    lanes: list[tuple[_Edge, float, float, float]] = []
    out_off: dict[str, int] = {}
    in_off: dict[str, int] = {}
    far.sort(key=lambda e: (abs(pos[e.t.target][1] - pos[e.t.source][1]), e.t.index))
    for i, e in enumerate(far):
        sx, sy = pos[e.t.source]
        tx, ty = pos[e.t.target]
        lx = lane0 + i * 14
        ko = out_off.get(e.t.source, 0)
        out_off[e.t.source] = ko + 1
        ki = in_off.get(e.t.target, 0)
        in_off[e.t.target] = ki + 1
        y1 = sy + NODE_H / 2 + 6 + 7 * ko
        y2 = ty + NODE_H / 2 - 6 - 7 * ki
        x1 = sx + NODE_W
        x2 = tx + NODE_W
        parts.append(f'<path class="edge far" d="M{x1:.1f},{y1:.1f} L{lx:.1f},{y1:.1f} '
                     f'L{lx:.1f},{y2:.1f} L{x2 + 2:.1f},{y2:.1f}" '
                     'marker-end="url(#baliza-arrow)"/>')
        lanes.append((e, lx, y1, y2))
    labels_x = lane0 + len(far) * 14 + 16
    placed: list[tuple[float, float]] = []
    max_right = labels_x
    for e, lx, y1, y2 in sorted(lanes, key=lambda a: (a[2] + a[3]) / 2):
        h = len(e.label) * LINE_H
        mid = (y1 + y2) / 2
        y0 = mid - h / 2
        for a, b in placed:
            if y0 < b + 6 and y0 + h > a:
                y0 = b + 6
        placed.append((y0, y0 + h))
        ly = y0 + LINE_H - 3
        parts.append(f'<path class="leader" d="M{lx:.1f},{ly - 4:.1f} '
                     f'L{labels_x - 4:.1f},{ly - 4:.1f}"/>')
        for j, line in enumerate(e.label):
            parts.append(_text(labels_x, ly + j * LINE_H, line, "lid" if j == 0 else "lg"))
        max_right = max(max_right, labels_x + _width(e.label))
    # nodes on top
    for s in table.states:
        x, y = pos[s.name]
        cls = "node final" if s.final else "node"
        parts.append(f'<rect class="{cls}" x="{x:.1f}" y="{y:.1f}" width="{NODE_W}" '
                     f'height="{NODE_H}" rx="8"/>')
        if s.final:
            parts.append(f'<rect class="node inner" x="{x + 3:.1f}" y="{y + 3:.1f}" '
                         f'width="{NODE_W - 6}" height="{NODE_H - 6}" rx="6"/>')
        parts.append(_text(x + NODE_W / 2, y + 17, s.name, "sn", "middle"))
        for j, o in enumerate(("speed", "steer")):
            text = f"{o} = {s.outputs[o]}"
            if len(text) > 30:
                text = text[:29] + "…"
            parts.append(_text(x + NODE_W / 2, y + 31 + 12 * j, text, "so", "middle"))
    ix, iy = pos[table.initial.name]
    cx = ix + NODE_W / 2
    parts.append(f'<circle class="start" cx="{cx:.1f}" cy="{iy - 26:.1f}" r="6"/>')
    parts.append(f'<path class="edge" d="M{cx:.1f},{iy - 20:.1f} L{cx:.1f},{iy:.1f}" '
                 'marker-end="url(#baliza-arrow)"/>')
    width = max(max_right, content_right) + 16
    height = max(height_nodes, max([b for _, b in placed] + [0])) + 16
    name = title or f"state machine of table {table.id}"
    head = (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:.0f} {height:.0f}" '
            f'width="{width:.0f}" height="{height:.0f}" role="img" '
            f'aria-labelledby="baliza-diagram-title" class="diagram">'
            f'<title id="baliza-diagram-title">{escape(name)}</title>'
            '<defs><marker id="baliza-arrow" viewBox="0 0 10 10" refX="9" refY="5" '
            'markerWidth="7" markerHeight="7" orient="auto-start-reverse">'
            '<path d="M0,0 L10,5 L0,10 z" fill="#333"/></marker></defs>'
            '<style>'
            '.edge{fill:none;stroke:#333;stroke-width:1.3}'
            '.far{stroke:#555;stroke-dasharray:5 3}'
            '.leader{fill:none;stroke:#888;stroke-width:.8;stroke-dasharray:1 2}'
            '.node{fill:#eef3fb;stroke:#2b4c7e;stroke-width:1.4}'
            '.inner{fill:none}'
            '.start{fill:#333}'
            'text{font-family:DejaVu Sans,Verdana,Arial,sans-serif;fill:#111}'
            '.sn{font-size:13px;font-weight:bold}'
            '.so{font-size:10px;fill:#333}'
            '.lid{font-size:11px;font-weight:bold}'
            '.lg{font-size:10.5px}'
            '</style>')
    return head + "".join(parts) + "</svg>"
