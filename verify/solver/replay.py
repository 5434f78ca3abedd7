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


def confirm(table: Table, inputs: Sequence[Mapping[str, float]],
            accept: Callable[[list[dict[str, Any]], str | None], bool],
            expected: Sequence[str] | None = None, tries: int = 12,
            seed: int = 0) -> list[dict[str, Any]] | None:
    """Replay ``inputs`` and probes around them; the first trace ``accept`` takes.

    A model found by z3 often sits exactly on a guard's boundary, where float
    rounding may decide the other way. The probes first nudge, one at a time, the
    readings of the first tick where the replay leaves the states z3 predicted
    (``expected``, the state after each tick) by relative epsilons in both
    directions, then every reading of the last ticks together (both signs, then
    seeded random signs). Every probe is a real input sequence, replayed in full.
    """
    rows, err = replay(table, inputs)
    if accept(rows, err):
        return rows
    domains = {i.name: (i.lo, i.hi) for i in table.inputs}

    def nudged(v: float, name: str, sign: float, eps: float) -> float:
        lo, hi = domains[name]
        return min(hi, max(lo, v + sign * eps * max(1.0, abs(v))))

    probes: list[list[dict[str, float]]] = []
    if expected is not None:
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
        rows, err = replay(table, p)
        if accept(rows, err):
            return rows
    return None
