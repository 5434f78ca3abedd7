"""Both tables in plain floats: one tick from a given configuration, or a trace from
the initial state, through their reference engines (:class:`baliza.fsm.engine.TableController`).

Nothing is reported as a behaviour difference that these replays do not show.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from baliza.fsm.engine import ControllerError, TableController
from baliza.rules.model import OUTPUTS, Table
from baliza.verify.diff.structure import Pairing

_ENGINES: dict[int, tuple[Table, TableController]] = {}


def engine(table: Table) -> TableController:
    """A reference engine of ``table`` (cached per table object)."""
    hit = _ENGINES.get(id(table))
    if hit is None or hit[0] is not table:
        if len(_ENGINES) > 16:
            _ENGINES.clear()
        hit = (table, TableController(table, record=False))
        _ENGINES[id(table)] = hit
    return hit[1]


def readings(table: Table, inputs: Mapping[str, float | None]) -> dict[str, float]:
    """The engine's readings of ``inputs`` (``None``: no reading, NaN)."""
    out = {}
    for i in table.inputs:
        v = inputs.get(i.name)
        out[i.name] = math.nan if v is None else float(v)
    return out


def _row(ctl: TableController, table: Table, source: str, inputs: Mapping[str, float | None]
         ) -> dict[str, Any]:
    before = ctl.registers
    try:
        r = ctl.step(readings(table, inputs))
    except ControllerError as exc:
        return {"source": source, "transition": None, "state": source, "registers": before,
                "outputs": {}, "error": str(exc), "element": exc.element}
    return {"source": source, "transition": r.transition, "state": r.state,
            "registers": dict(r.registers), "outputs": {"speed": r.speed, "steer": r.steer},
            "error": None, "element": None}


def one_tick(table: Table, state: str, registers: Mapping[str, float],
             inputs: Mapping[str, float | None]) -> dict[str, Any]:
    """What ``table`` does on one tick from ``state`` with ``registers`` [mm, rad]:
    ``transition`` (None: stays), ``state`` after, ``registers`` after, ``outputs``
    (``speed`` [mm/s], ``steer`` [rad]) and ``error`` (the engine's message, or None)."""
    ctl = engine(table)
    ctl.restore(state, {r.name: registers[r.name] for r in table.registers
                        if r.name in registers})
    return _row(ctl, table, state, inputs)


def differs(kind: str, item: str, a: Mapping[str, Any], b: Mapping[str, Any],
            p: Pairing) -> bool:
    """Whether the rows ``a`` (OLD) and ``b`` (NEW) of one tick differ in ``kind``."""
    if kind == "error":
        return (a["error"] is None) != (b["error"] is None)
    if a["error"] is not None or b["error"] is not None:
        return False
    if kind == "fires":
        return p.new_transition(a["transition"]) != b["transition"] or \
            (a["transition"] is None) != (b["transition"] is None)
    if kind == "target":
        return p.new_state(a["state"]) != b["state"]
    if kind == "register":
        return bool(a["registers"][item] != b["registers"][item])
    return bool(a["outputs"][item] != b["outputs"][item])


def kinds_of(old: Table, new: Table) -> list[tuple[str, str]]:
    """Every (kind, item) compared between ``old`` and ``new``."""
    regs = [r.name for r in old.registers if r.name in {x.name for x in new.registers}]
    return ([("fires", ""), ("target", "")] + [("register", r) for r in regs]
            + [("output", o) for o in OUTPUTS] + [("error", "")])


def trace(old: Table, new: Table, p: Pairing, inputs: Sequence[Mapping[str, float | None]]
          ) -> tuple[list[dict[str, Any]], int | None, list[tuple[str, str]]]:
    """Both engines from their initial states on ``inputs``, in lockstep.

    Returns the rows (``inputs``, ``old``, ``new`` per tick) up to and including the
    first tick where they differ, that tick's index (None: none differs) and the
    (kind, item) pairs that differ there."""
    co, cn = engine(old), engine(new)
    co.reset()
    cn.reset()
    rows: list[dict[str, Any]] = []
    kinds = kinds_of(old, new)
    for k, x in enumerate(inputs):
        a = _row(co, old, co.state, x)
        b = _row(cn, new, cn.state, x)
        rows.append({"step": k, "inputs": dict(x), "old": a, "new": b})
        bad = [(kd, it) for kd, it in kinds if differs(kd, it, a, b, p)]
        if p.new_state(a["source"]) != b["source"]:
            bad = bad or [("target", "")]
        if bad:
            return rows, k, bad
        if a["error"] is not None:  # both failed alike: the run is over for both
            return rows, None, []
    return rows, None, []
