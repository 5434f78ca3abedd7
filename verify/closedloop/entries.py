"""The entries of a search space: ``NAME: range`` values and ``--range`` options.

:func:`parse_entries` turns the plain data of a space (a space file, a preset, the
``--range`` options) into the field values of
:class:`~baliza.verify.closedloop.space.SearchSpace`; range bounds may be numbers or
expressions over the table's constants. :func:`parse_range_option` reads one
``--range NAME=LO,HI`` option into such an entry. Used by :mod:`.space`
(:meth:`~baliza.verify.closedloop.space.SearchSpace.with_ranges`, presets) and
re-exported from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from baliza.rules.errors import Loc, RuleError
from baliza.rules.evaluate import compile_scalar
from baliza.rules.expr import Symbol, parse_expr
from baliza.rules.model import Table
from baliza.verify.closedloop.dimensions import (
    FAULT_MENU,
    FLOAT_DIMS,
    SPACE_KEYS,
    Interval,
    SpaceError,
    fault_template,
)


def _constant_env(table: Table) -> tuple[dict[str, Symbol], dict[str, float]]:
    from baliza.rules.expr import CONSTANTS

    consts = dict(table.constants)
    return {k: Symbol(k, "const" if k in CONSTANTS else "param") for k in consts}, consts


def _short(v: Any, limit: int = 40) -> str:
    """``repr(v)`` cut for messages (a 400-digit number, a deep list)."""
    try:
        text = repr(v)
    except (ValueError, RecursionError):
        return "a value too large to print"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number(value: Any, table: Table, where: str) -> float:
    """A bound: a number or an expression over the table's constants."""
    if isinstance(value, bool):
        raise SpaceError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            out = float(value)
        except OverflowError:
            raise SpaceError(f"{where}: {_short(value)} is too large (not a finite "
                             "float)") from None
    elif isinstance(value, str):
        scope, env = _constant_env(table)
        try:
            expr = parse_expr(value, Loc(where, 1, 1), scope, expect="num", path=where)
            out = float(compile_scalar(expr)(env))
        except RuleError as exc:
            raise SpaceError(f"{where}: {exc.args[0] if exc.args else exc}") from None
        except (ArithmeticError, ValueError) as exc:
            raise SpaceError(f"{where}: cannot evaluate {value!r}: {exc}") from None
    else:
        raise SpaceError(f"{where}: expected a number or an expression, got {_short(value)}")
    if not math.isfinite(out):
        raise SpaceError(f"{where}: {_short(value)} is not finite")
    return out


def _interval(value: Any, table: Table, where: str) -> Interval:
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise SpaceError(f"{where}: expected [lo, hi], got {len(value)} items")
        bounds = []
        for i, v in enumerate(value):
            try:
                bounds.append(_number(v, table, f"{where}[{i}]"))
            except SpaceError as exc:
                raise SpaceError(str(exc), (i,)) from None
        lo, hi = bounds
    else:
        lo = hi = _number(value, table, where)
    try:
        return Interval(lo, hi)
    except SpaceError as exc:
        raise SpaceError(f"{where}: {exc}") from None


def parse_entries(items: Mapping[str, Any], table: Table, source: str) -> dict[str, Any]:
    """The :class:`~baliza.verify.closedloop.space.SearchSpace` fields of ``items``.

    ``source`` names where they come from, in messages; a ``faults`` entry without
    ``max_faults`` allows one fault per run.
    """
    out: dict[str, Any] = {}
    for key, value in items.items():
        try:
            _parse_entry(out, key, value, table, source)
        except SpaceError as exc:
            raise SpaceError(str(exc), (key, *exc.path)) from None
    if out.get("faults") and "max_faults" not in out:
        out["max_faults"] = 1
    return out


def _parse_entry(out: dict[str, Any], key: str, value: Any, table: Table, source: str) -> None:
    """Parse one ``key: value`` of a space into ``out`` (raises :class:`SpaceError`)."""
    where = f"{source}: {key}"
    if key not in SPACE_KEYS:
        raise SpaceError(f"{where}: unknown dimension; expected one of "
                         f"{', '.join(SPACE_KEYS)}")
    if key == "preset":
        return
    if key in FLOAT_DIMS:
        if key == "start_offset" and value is None:
            out[key] = None
        else:
            out[key] = _interval(value, table, where)
    elif key == "fault_time":
        out[key] = _interval(value, table, where)
    elif key == "noise":
        vals = value if isinstance(value, list) else [value]
        if not vals or not all(isinstance(v, bool) for v in vals):
            raise SpaceError(f"{where}: expected true, false or [false, true]")
        out[key] = tuple(sorted(set(vals)))
    elif key == "seed":
        vals = value if isinstance(value, list) else [value, value]
        if (len(vals) != 2 or not all(isinstance(v, int) and not isinstance(v, bool)
                                      for v in vals)):
            raise SpaceError(f"{where}: expected an integer or [lo, hi]")
        out[key] = (int(vals[0]), int(vals[1]))
    elif key == "faults":
        vals = value if isinstance(value, list) else [value]
        if not all(isinstance(v, str) for v in vals):
            raise SpaceError(f"{where}: expected fault names (KIND or SENSOR:KIND), e.g. "
                             f"{', '.join(FAULT_MENU)}")
        names = []
        for i, v in enumerate(vals):
            try:
                names.append(fault_template(v).name)
            except SpaceError as exc:
                raise SpaceError(f"{where}: {exc}",
                                 (i,) if isinstance(value, list) else ()) from None
        out[key] = tuple(names)
    elif key == "max_faults":
        if not isinstance(value, int) or isinstance(value, bool):
            raise SpaceError(f"{where}: expected an integer")
        out[key] = value


def parse_range_option(item: str) -> tuple[str, Any]:
    """``"start_heading=-1 deg,1 deg"`` -> ``("start_heading", ["-1 deg", "1 deg"])``.

    Also ``noise=on|off|both``, ``seed=LO,HI``, ``faults=dropout,stuck``,
    ``max_faults=N`` and ``start_offset=default``.
    """
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SpaceError(f"bad --range {item!r}; expected NAME=LO,HI or NAME=VALUE")
    value = value.strip()
    parts = [v.strip() for v in value.split(",")] if value else []
    if key == "noise":
        table = {"on": [True], "off": [False], "both": [False, True], "true": [True],
                 "false": [False]}
        if value.lower() not in table:
            raise SpaceError("--range noise=on|off|both")
        return key, table[value.lower()]
    if key in ("seed", "max_faults"):
        try:
            nums = [int(v) for v in parts]
        except ValueError:
            raise SpaceError(f"bad --range {item!r}: integers expected") from None
        if key == "max_faults":
            if len(nums) != 1:
                raise SpaceError("--range max_faults=N")
            return key, nums[0]
        if len(nums) not in (1, 2):
            raise SpaceError("--range seed=LO,HI")
        return key, nums * 2 if len(nums) == 1 else nums
    if key == "faults":
        return key, [v for v in parts if v]
    if key == "start_offset" and value == "default":
        return key, None
    if len(parts) not in (1, 2) or not all(parts):
        raise SpaceError(f"bad --range {item!r}; expected NAME=LO,HI or NAME=VALUE")
    vals: list[Any] = [_maybe_float(v) for v in parts]
    return key, vals if len(vals) == 2 else vals[0]


def _maybe_float(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


__all__ = ["parse_entries", "parse_range_option"]
