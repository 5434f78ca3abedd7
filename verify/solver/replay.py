"""Witnesses in floats: every trace z3 finds is replayed on the reference engine.

:func:`replay` runs :class:`fsm.engine.TableController` on a sequence of
readings; :func:`confirm` replays a model's readings and, when float rounding
decides a boundary case the other way, nudged copies of them, and returns the
first replayed trace the caller accepts. Nothing is reported as a witness that
the engine did not show.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from baliza.rules.model import Table
from baliza.verify.solver.options import Options

_CONTROLLERS: dict[int, tuple[Table, Any]] = {}


def _controller(table: Table) -> Any:
    from baliza.fsm.engine import TableController

    hit = _CONTROLLERS.get(id(table))
    if hit is None or hit[0] is not table:
        if len(_CONTROLLERS) > 8:
            _CONTROLLERS.clear()
        hit = (table, TableController(table, record=False))
        _CONTROLLERS[id(table)] = hit
    ctl = hit[1]
    ctl.reset()
    return ctl


def replay(table: Table, inputs: Sequence[Mapping[str, float]]) -> tuple[list[dict[str, Any]],
                                                                         str | None]:
    """Run the reference engine (:class:`fsm.engine.TableController`, from its
    initial state) on ``inputs``; the trace rows and the engine's error, if any."""
    from baliza.fsm.engine import ControllerError

    ctl = _controller(table)
    rows: list[dict[str, Any]] = []
    for k, x in enumerate(inputs):
        regs_before = ctl.registers
        state_before = ctl.state
        try:
            r = ctl.step(x)
        except ControllerError as exc:
            rows.append({"step": k, "source": state_before, "state": state_before,
                         "inputs": dict(x), "registers": regs_before, "outputs": {},
                         "transition": None, "error": str(exc)})
            return rows, str(exc)
        rows.append({"step": k, "source": r.source, "state": r.state, "inputs": dict(r.inputs),
                     "registers": dict(r.registers),
                     "outputs": {"speed": r.speed, "steer": r.steer},
                     "transition": r.transition})
    return rows, None


def violates_assumptions(table: Table, options: Options | None,
                         inputs: Sequence[Mapping[str, float]]) -> str | None:
    """The first environment assumption of ``options`` that the input sequence
    breaks (in floats, as :meth:`verify.solver.transition.Encoder.link` states it),
    or ``None``. A witness must be an input sequence the assumptions allow."""
    if options is None or not options.max_step:
        return None
    for i in table.inputs:
        if i.max_step is None:
            continue
        last: float | None = None
        since = 0
        for k, x in enumerate(inputs):
            v = x.get(i.name, math.nan)
            since += 1
            if not _present(v, i.lo, i.hi):
                continue
            if last is not None:
                bound = i.max_step * since
                diff = _distance(last, float(v), i)
                if diff > bound * (1 + 1e-12) + 1e-12:
                    return (f"{i.name} changes by {diff!r} in {since} tick(s) at tick {k}, "
                            f"more than max_step {i.max_step:g} per tick")
            last, since = float(v), 0
    return None


#: Longest realised trace [ticks]: a witness needing more ticks than this to respect
#: max_step is not realised (its verdict stays unknown).
MAX_REALISED = 1000


def realisation_ticks(table: Table, inputs: Sequence[Mapping[str, float]]) -> int:
    """A lower bound on the ticks of any realisation of ``inputs`` under every
    declared ``max_step`` (``len(inputs)`` when none is needed): each jump needs at
    least its distance over max_step ticks since the reading before it.
    :func:`realise` may need a few more (its inserted ticks repeat the readings of
    the other inputs, which restarts their count).

    Examples
    --------
    >>> from baliza.rules import load
    >>> realisation_ticks(load("paper"), [{"odometer": 0.0}, {"odometer": 120.0}])
    4
    """
    limited = [i for i in table.inputs if i.max_step]
    last: dict[str, tuple[float, int]] = {}
    pos = 0
    for x in inputs:
        need = 0
        for i in limited:
            v = x.get(i.name, math.nan)
            if i.name in last and _present(v, i.lo, i.hi):
                a, at = last[i.name]
                gap = math.ceil(_distance(a, float(v), i) / float(i.max_step or math.inf)
                                * (1 - 1e-12))
                need = max(need, gap - (pos - at))
        pos += need
        for i in limited:
            v = x.get(i.name, math.nan)
            if _present(v, i.lo, i.hi):
                last[i.name] = (float(v), pos)
        pos += 1
    return pos


def _present(v: Any, lo: float, hi: float) -> bool:
    return isinstance(v, float | int) and math.isfinite(v) and lo <= v <= hi


def realise(table: Table, inputs: Sequence[Mapping[str, float]], variant: int,
            limit: int | None = None) -> tuple[list[dict[str, float]], list[int]] | None:
    """An input sequence that respects every declared ``max_step`` and passes through
    ``inputs``: before a tick whose readings jump further from the last present ones
    than max_step allows, insert the fewest ticks that make every jump admissible.
    ``variant`` says what the inserted ticks read: 0, the limited inputs move in
    equal steps (along the shorter arc for a compass) and the others keep their
    earlier reading; 1, the same with the others at their later reading; 2, the
    jumping inputs are missing (a dropout: the bound across missing readings
    allows the jump) and the rest as in 0; 3, every reading is missing (a
    dropout of every sensor: a guard that reads an input cannot fire meanwhile).

    Returns the sequence and the index in it of every tick of ``inputs``, or
    ``None`` when nothing needed inserting or more than :data:`MAX_REALISED` ticks
    (or ``limit``, when given) would be needed.

    Examples
    --------
    >>> from baliza.rules import load
    >>> t = load("paper")
    >>> seq, index = realise(t, [{"odometer": 0.0}, {"odometer": 120.0}], 0)
    >>> [x["odometer"] for x in seq], index
    ([0.0, 40.0, 80.0, 120.0], [0, 3])
    """
    limited = [i for i in table.inputs if i.max_step]
    cap = MAX_REALISED if limit is None else min(MAX_REALISED, limit + 1)
    out: list[dict[str, float]] = []
    index: list[int] = []
    last: dict[str, tuple[float, int]] = {}   # input -> (last present value, its tick)
    for x in inputs:
        pos = len(out)
        need, jumping = 0, set()
        for i in limited:
            v = x.get(i.name, math.nan)
            if i.name in last and _present(v, i.lo, i.hi):
                a, at = last[i.name]
                step = float(i.max_step or math.inf)
                gap = math.ceil(_distance(a, float(v), i) / step * (1 - 1e-12))
                if gap > pos - at:
                    jumping.add(i.name)
                    need = max(need, gap - (pos - at))
        if pos + need >= cap:
            return None
        for j in range(need):
            row = dict(out[-1] if out and variant != 1 else x)
            if variant == 3:
                row = {k: math.nan for k in row}
            for i in limited:
                v = x.get(i.name, math.nan)
                if i.name not in last or not _present(v, i.lo, i.hi):
                    continue
                if variant == 3 or variant == 2 and i.name in jumping:
                    row[i.name] = math.nan
                    continue
                a, at = last[i.name]
                row[i.name] = _between(a, float(v), (pos + j - at) / (pos + need - at), i)
            out.append(row)
        out.append(dict(x))
        index.append(len(out) - 1)
        for k in range(pos, len(out)):
            for i in limited:
                v = out[k].get(i.name, math.nan)
                if _present(v, i.lo, i.hi):
                    last[i.name] = (float(v), k)
    if len(out) == len(inputs):
        return None
    return out, index


def _distance(a: float, b: float, spec: Any) -> float:
    """How far reading ``b`` is from ``a`` (a compass: around the circle)."""
    d = abs(b - a)
    if spec.unit == "rad" and abs((spec.hi - spec.lo) - 2 * math.pi) <= 1e-9:
        d = min(d, (spec.hi - spec.lo) - d)
    return d


def _between(a: float, b: float, frac: float, spec: Any) -> float:
    """The point ``frac`` of the way from reading ``a`` to ``b`` (a compass: along
    the shorter arc, wrapped into the range)."""
    d = b - a
    turn = spec.hi - spec.lo
    if spec.unit == "rad" and abs(turn - 2 * math.pi) <= 1e-9 and abs(d) > turn / 2:
        d = d - math.copysign(turn, d)
        v = a + frac * d
        if v > spec.hi:
            v -= turn
        elif v < spec.lo:
            v += turn
        return v
    return min(spec.hi, max(spec.lo, a + frac * d))


def confirm(table: Table, inputs: Sequence[Mapping[str, float]],
            accept: Callable[[list[dict[str, Any]], str | None, int], bool],
            expected: Sequence[str] | None = None, tries: int = 12,
            seed: int = 0, options: Options | None = None,
            budget: int | None = None,
            report: dict[str, Any] | None = None) -> list[dict[str, Any]] | None:
    """Replay ``inputs`` and probes around them; the first trace ``accept`` takes.

    ``budget``: replayed ticks the realisations may spend (default
    :data:`REALISE_BUDGET`). ``report``, when given, receives ``deviation``: the
    first tick where the replay leaves ``expected`` even after
    :func:`repair_partial` (``len(inputs)`` when it follows it to the end).

    ``accept(rows, error, n)`` judges the rows of a replay of ``n`` ticks (``n`` is
    more than ``len(inputs)`` for a realisation, see below).

    A model found by z3 often sits exactly on a guard's boundary, where float
    rounding may decide the other way. The probes first nudge, one at a time, the
    readings of the first tick where the replay leaves the states z3 predicted
    (``expected``, the state after each tick) by relative epsilons in both
    directions, then every reading of the last ticks together (both signs, then
    seeded random signs). Every probe is a real input sequence, replayed in full,
    and must respect the environment assumptions of ``options``
    (:func:`violates_assumptions`): a sequence that breaks ``max_step`` is replaced
    by its realisations (:func:`realise`), which pass through the same readings
    with the ticks in between that a real sensor would show.
    """
    realised = _Realiser(table, options, accept,
                         REALISE_BUDGET if budget is None else budget)
    rows, err = replay(table, inputs)
    if violates_assumptions(table, options, inputs) is None:
        if accept(rows, err, len(inputs)):
            return rows
    else:
        hit = realised.first(inputs)
        if hit is not None:
            return hit
    domains = {i.name: (i.lo, i.hi) for i in table.inputs}

    def nudged(v: float, name: str, sign: float, eps: float) -> float:
        lo, hi = domains[name]
        return min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))

    probes: list[list[dict[str, float]]] = []
    if expected is not None:
        fixed, dev = repair_partial(table, inputs, expected)
        if report is not None:
            report["deviation"] = dev
        if dev >= len(fixed):
            probes.append(fixed)
        got = [r["state"] if "error" not in r else "!" for r in rows]
        j = next((i for i, (a, b) in enumerate(zip(got, expected, strict=False)) if a != b),
                 len(inputs) - 1)
        j = min(j, len(inputs) - 1)
        for eps in (1e-12, 1e-9, 1e-6, 1e-3):
            for name, v in inputs[j].items():
                if math.isnan(v):
                    continue
                for sign in (1.0, -1.0):
                    p = [dict(x) for x in inputs]
                    p[j][name] = nudged(v, name, sign, eps)
                    probes.append(p)
    rng = random.Random(seed)
    for n in range(tries):
        eps = (1e-9, 1e-6, 1e-3)[n % 3]
        p = []
        for x in inputs:
            y = {}
            for k, v in x.items():
                sign = (1.0, -1.0)[n // 3 % 2] if n < 6 else rng.choice((-1.0, 0.0, 1.0))
                y[k] = v if math.isnan(v) else nudged(v, k, sign, eps)
            p.append(y)
        probes.append(p)
    for p in probes:
        if violates_assumptions(table, options, p) is not None:
            hit = realised.first(p)
            if hit is not None:
                return hit
            continue
        rows, err = replay(table, p)
        if accept(rows, err, len(p)):
            return rows
    return None


#: Replays :func:`repair_partial` may spend on one input sequence.
REPAIR_REPLAYS = 400

#: Ticks before the deviating one whose readings :func:`repair_partial` also nudges.
REPAIR_LOOKBACK = 3


def _deviation(table: Table, inputs: Sequence[Mapping[str, float]],
               expected: Sequence[str]) -> int:
    """The first tick whose replayed state differs from ``expected`` (``len(inputs)``
    when none does)."""
    rows, _ = replay(table, inputs)
    got = [r["state"] if "error" not in r else "!" for r in rows]
    return next((i for i, (a, b) in enumerate(zip(got, expected, strict=False)) if a != b),
                len(inputs))


def repair_partial(table: Table, inputs: Sequence[Mapping[str, float]],
                   expected: Sequence[str]) -> tuple[list[dict[str, float]], int]:
    """Nudge readings, greedily, until the replay follows ``expected`` (the states z3
    predicted after each tick), within :data:`REPAIR_REPLAYS` replays; the sequence
    that got farthest and the first tick where its replay leaves ``expected``
    (``len(inputs)`` when it follows it to the end).

    A z3 model often sits on the boundary of several guards at once (``SF1 = 299``
    beside ``SF1 > 299``; a latched ``R`` equal to ``R_min``), where float rounding
    takes the other branch. Each round nudges one reading by a relative epsilon
    (smallest first, both signs) at the first deviating tick or, when that does not
    help, at one of the :data:`REPAIR_LOOKBACK` ticks before it (where a register
    that the deviating guard reads was latched), and keeps the first nudge that
    moves the deviation later.

    Examples
    --------
    >>> from baliza.rules import load
    >>> t = load("paper")
    >>> x = {"SF1": 299.0, "SF2": 20.0, "SF3": 20.0, "SR1": 20.0, "SR2": 20.0,
    ...      "SR3": 20.0, "heading": 0.0, "odometer": 0.0}
    >>> fixed, j = repair_partial(t, [x], ["MEASURE"])
    >>> fixed[0]["SF1"] > 299.0, j
    (True, 1)
    """
    domains = {i.name: (i.lo, i.hi) for i in table.inputs}
    cur = [dict(x) for x in inputs]
    left = REPAIR_REPLAYS
    j = _deviation(table, cur, expected)
    while j < len(cur):
        best: list[dict[str, float]] | None = None
        for at in range(j, max(-1, j - REPAIR_LOOKBACK - 1), -1):
            for eps in (1e-12, 1e-9, 1e-6, 1e-3):
                for name in sorted(cur[at]):
                    v = cur[at][name]
                    if math.isnan(v):
                        continue
                    for sign in (1.0, -1.0):
                        if left <= 0:
                            return cur, j
                        lo, hi = domains.get(name, (-math.inf, math.inf))
                        p = [dict(x) for x in cur]
                        p[at][name] = min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))
                        left -= 1
                        j2 = _deviation(table, p, expected)
                        if j2 > j:
                            best, j = p, j2
                            break
                    if best is not None:
                        break
                if best is not None:
                    break
            if best is not None:
                break
        if best is None:
            return cur, j
        cur = best
    return cur, j


#: Halvings :func:`shrink_jumps` tries for one jump.
SHRINK_HALVINGS = 40


def shrink_jumps(table: Table, inputs: Sequence[Mapping[str, float]],
                 ok: Callable[[Sequence[Mapping[str, float]]], bool],
                 more: Callable[[], bool] = lambda: True) -> list[dict[str, float]] | None:
    """A copy of ``inputs`` whose jumps beyond ``max_step`` are pulled towards the
    reading before them while ``ok`` (a replay judged as the original was) still
    holds: in tick order, each jumping reading is moved half-way back, again and
    again (at most :data:`SHRINK_HALVINGS` times), and the last value that ``ok``
    took is kept. ``None`` when no jump shrank; ``more()`` false stops early.

    A witness of ``S4.parallel`` in ``corrected`` that z3 found with the odometer at
    -999999 mm (the end of its range) needs only about -1000 mm to fire the same
    transitions; its realisation under max_step then takes about 40 ticks instead
    of 20000.

    Examples
    --------
    >>> from baliza.rules import load
    >>> t = load("paper")
    >>> x = {"SF1": 20.0, "SF2": 20.0, "SF3": 20.0, "SR1": 20.0, "SR2": 20.0,
    ...      "SR3": 20.0, "heading": 0.0, "odometer": 0.0}
    >>> far = [x, {**x, "odometer": 800000.0}]
    >>> got = shrink_jumps(t, far, lambda seq: seq[-1]["odometer"] >= 1000.0)
    >>> 1000.0 <= got[-1]["odometer"] < 2000.0
    True
    """
    limited = [i for i in table.inputs if i.max_step]
    cur = [dict(x) for x in inputs]
    changed = False
    for k in range(1, len(cur)):
        for i in limited:
            v = cur[k].get(i.name, math.nan)
            prev = next((float(cur[j][i.name]) for j in range(k - 1, -1, -1)
                         if _present(cur[j].get(i.name, math.nan), i.lo, i.hi)), None)
            if prev is None or not _present(v, i.lo, i.hi):
                continue
            if _distance(prev, float(v), i) <= float(i.max_step or math.inf):
                continue
            frac = 1.0
            for _ in range(SHRINK_HALVINGS):
                if not more():
                    return cur if changed else None
                frac /= 2
                trial = [dict(x) for x in cur]
                trial[k][i.name] = _between(prev, float(v), frac, i)
                if not ok(trial):
                    break
                cur, changed = trial, True
    return cur if changed else None


class _Realiser:
    """Realisations (:func:`realise`) of input sequences that break ``max_step``,
    replayed: the first that ``accept`` takes. Spends at most
    :data:`REALISE_BUDGET` replayed ticks per :func:`confirm` (deterministic)."""

    def __init__(self, table: Table, options: Options | None,
                 accept: Callable[[list[dict[str, Any]], str | None, int], bool],
                 budget: int) -> None:
        self.table, self.accept = table, accept
        self.on = options is not None and options.max_step
        self.left = budget

    def first(self, inputs: Sequence[Mapping[str, float]]) -> list[dict[str, Any]] | None:
        if not self.on:
            return None
        hit = self._realised(inputs)
        if hit is not None or self.left <= len(inputs):
            return hit
        # z3 likes the ends of a range: a jump far beyond what a realisation may
        # insert ticks for, where a much shorter one makes the same transitions fire
        # (only then: a realisation that fits was replayed above already)
        if realisation_ticks(self.table, inputs) < min(MAX_REALISED, self.left):
            return None
        shorter = self._shrunk(inputs)
        return None if shorter is None else self._realised(shorter)

    def _shrunk(self, inputs: Sequence[Mapping[str, float]]) -> list[dict[str, float]] | None:
        def ok(seq: Sequence[Mapping[str, float]]) -> bool:
            self.left -= len(seq)
            rows, err = replay(self.table, seq)
            return self.accept(rows, err, len(seq))

        if not ok(inputs):
            return None
        return shrink_jumps(self.table, inputs, ok, lambda: self.left > len(inputs))

    def _realised(self, inputs: Sequence[Mapping[str, float]]) -> list[dict[str, Any]] | None:
        for variant in (0, 1, 2, 3):
            if self.left <= len(inputs):
                return None
            got = realise(self.table, inputs, variant, limit=self.left)
            if got is None or len(got[0]) > self.left:
                continue
            seq = got[0]
            self.left -= len(seq)
            rows, err = replay(self.table, seq)
            if self.accept(rows, err, len(seq)):
                return rows
        return None


#: Replayed ticks that :func:`confirm` may spend on realisations of one witness.
REALISE_BUDGET = 50_000

#: The budget of the reachability rounds' realisations (they try many models).
REACH_REALISE_BUDGET = 5_000
