"""Seeded mutants of a rule table: the edits developers really make, and some they regret.

A mutant is the table's *text* with one edit applied at a real line, so every
location a tool reports still points into a file a person can open. The
operators:

``swap-comparison``  ``<`` <-> ``>``, ``<=`` <-> ``>=`` (and ``<`` <-> ``<=``)
``swap-arithmetic``  ``+`` <-> ``-``, ``*`` <-> ``/``
``swap-boolean``     ``and`` <-> ``or``
``flip-sign``        a leading ``-`` of a ``speed:``/``steer:`` output removed or added
``delete-transition`` one transition removed (its whole block)
``swap-target``      the ``to:`` of two transitions exchanged
``perturb-number``   a number literal x0.5, x2, +1 or -1
``drop-unit``        a ``deg`` dropped (``30 deg`` -> ``30``)

>>> from baliza.rules import bundled_tables
>>> from pathlib import Path
>>> text = Path(bundled_tables()["paper"]).read_text(encoding="utf-8")
>>> ms = mutants(text, n=5, seed=0)
>>> len(ms), len({m.text for m in ms}) == len(ms), all(m.text != text for m in ms)
(5, True, True)
>>> ms == mutants(text, n=5, seed=0)
True
"""

from __future__ import annotations

import random
import re
from collections.abc import Callable
from dataclasses import dataclass

OPERATORS: tuple[str, ...] = ("swap-comparison", "swap-arithmetic", "swap-boolean", "flip-sign",
                              "delete-transition", "swap-target", "perturb-number", "drop-unit")


@dataclass(frozen=True)
class Mutant:
    """One edit of a table text.

    Attributes
    ----------
    operator : str
        One of :data:`OPERATORS`.
    line : int
        1-based line of the edit in the original text.
    description : str
        What was changed, e.g. ``"line 106: '>' -> '<'"``.
    text : str
        The whole mutated table.
    """

    operator: str
    line: int
    description: str
    text: str


_CMP = {"<=": ">=", ">=": "<=", "<": ">", ">": "<"}
_CMP_RE = re.compile(r"<=|>=|<|>")
_ARITH = {"+": "-", "-": "+", "*": "/", "/": "*"}
_ARITH_RE = re.compile(r"(?<=\s)[-+*/](?=\s)")
_BOOL_RE = re.compile(r"\b(and|or)\b")
_NUM_RE = re.compile(r"(?<![A-Za-z0-9_.])(\d+(?:\.\d+)?)(?![A-Za-z0-9_.])")
_DEG_RE = re.compile(r"(\d(?:[\d.]*))\s+deg\b")
_OUT_RE = re.compile(r"^(\s*(?:speed|steer):\s+)(-?)(.+)$")


def _expr_lines(lines: list[str]) -> list[int]:
    """Indexes of lines that hold an expression value (after ``key:``), not comments."""
    out = []
    for i, line in enumerate(lines):
        s = line.lstrip()
        if not s or s.startswith("#") or ":" not in s:
            continue
        if re.match(r"^\s*(-\s+)?(id|from|to|step|doc|source|table|unit|start|gap|lateral|"
                    r"length|arcs)\s*:", line):
            continue
        out.append(i)
    return out


def _code_part(line: str) -> tuple[str, str]:
    """``line`` split into its YAML content and a trailing comment."""
    m = re.search(r"\s+#", line)
    return (line[: m.start()], line[m.start():]) if m else (line, "")


def _edit_in_line(lines: list[str], rng: random.Random, pattern: re.Pattern[str],
                  repl: Callable[[re.Match[str]], str], name: str) -> Mutant | None:
    candidates = []
    for i in _expr_lines(lines):
        code, _ = _code_part(lines[i])
        value_at = code.index(":") + 1
        for m in pattern.finditer(code, value_at):
            candidates.append((i, m))
    if not candidates:
        return None
    i, m = rng.choice(candidates)
    code, comment = _code_part(lines[i])
    new = repl(m)
    edited = code[: m.start()] + new + code[m.end():] + comment
    out = list(lines)
    out[i] = edited
    return Mutant(name, i + 1, f"line {i + 1}: {m.group(0)!r} -> {new!r}", "".join(out))


def _transition_blocks(lines: list[str]) -> list[tuple[int, int]]:
    """``[start, end)`` line ranges of the items of the ``transitions:`` list."""
    try:
        top = next(i for i, ln in enumerate(lines) if ln.startswith("transitions:"))
    except StopIteration:
        return []
    blocks: list[tuple[int, int]] = []
    start = None
    for i in range(top + 1, len(lines)):
        ln = lines[i]
        if ln.strip() and not ln.startswith((" ", "#")):
            break
        if re.match(r"^\s*-\s+id:", ln):
            if start is not None:
                blocks.append((start, i))
            start = i
    if start is not None:
        end = i if lines[i].strip() and not lines[i].startswith((" ", "#")) else len(lines)
        blocks.append((start, end))
    return blocks


def _mutate(op: str, lines: list[str], rng: random.Random) -> Mutant | None:
    if op == "swap-comparison":
        return _edit_in_line(lines, rng, _CMP_RE, lambda m: _CMP[m.group(0)]
                             if rng.random() < 0.7 else {"<": "<=", "<=": "<", ">": ">=",
                                                         ">=": ">"}[m.group(0)], op)
    if op == "swap-arithmetic":
        return _edit_in_line(lines, rng, _ARITH_RE, lambda m: _ARITH[m.group(0)], op)
    if op == "swap-boolean":
        return _edit_in_line(lines, rng, _BOOL_RE,
                             lambda m: "or" if m.group(0) == "and" else "and", op)
    if op == "perturb-number":
        def perturb(m: re.Match[str]) -> str:
            v = float(m.group(1))
            new = rng.choice((v * 0.5, v * 2, v + 1, v - 1))
            return f"{new:g}" if new >= 0 else f"({new:g})"
        return _edit_in_line(lines, rng, _NUM_RE, perturb, op)
    if op == "drop-unit":
        return _edit_in_line(lines, rng, _DEG_RE, lambda m: m.group(1), op)
    if op == "flip-sign":
        idx = []
        for i, ln in enumerate(lines):
            m = _OUT_RE.match(_code_part(ln.rstrip("\n"))[0])
            if m is not None and m.group(3).strip() != "0":
                idx.append(i)
        if not idx:
            return None
        i = rng.choice(idx)
        eol = "\n" if lines[i].endswith("\n") else ""
        code, comment = _code_part(lines[i].rstrip("\n"))
        m = _OUT_RE.match(code)
        if m is None:  # pragma: no cover - idx holds matching lines only
            return None
        new = m.group(3) if m.group(2) else f"-({m.group(3)})"
        out = list(lines)
        out[i] = m.group(1) + new + comment + eol
        return Mutant(op, i + 1, f"line {i + 1}: sign of {code.strip()!r} flipped", "".join(out))
    blocks = _transition_blocks(lines)
    if op == "delete-transition" and blocks:
        a, b = rng.choice(blocks)
        out = lines[:a] + lines[b:]
        return Mutant(op, a + 1, f"lines {a + 1}-{b}: transition deleted", "".join(out))
    if op == "swap-target" and len(blocks) >= 2:
        (a1, b1), (a2, b2) = rng.sample(blocks, 2)
        t1 = next((i for i in range(a1, b1) if re.match(r"^\s*to:", lines[i])), None)
        t2 = next((i for i in range(a2, b2) if re.match(r"^\s*to:", lines[i])), None)
        if t1 is None or t2 is None or lines[t1].strip() == lines[t2].strip():
            return None
        out = list(lines)
        out[t1], out[t2] = lines[t2], lines[t1]
        return Mutant(op, t1 + 1, f"lines {t1 + 1} and {t2 + 1}: targets swapped", "".join(out))
    return None


def mutants(text: str, n: int, seed: int = 0,
            operators: tuple[str, ...] = OPERATORS) -> list[Mutant]:
    """``n`` distinct mutants of ``text`` (fewer if the operators run out), seeded.

    The operators are taken in turn, so every kind is represented; each mutant
    differs from ``text`` and from the others.
    """
    rng = random.Random(seed)
    lines = text.splitlines(keepends=True)
    seen = {text}
    out: list[Mutant] = []
    misses = 0
    k = 0
    while len(out) < n and misses < 50 * n:
        op = operators[k % len(operators)]
        k += 1
        m = _mutate(op, lines, rng)
        if m is None or m.text in seen:
            misses += 1
            continue
        seen.add(m.text)
        out.append(m)
    return out
