"""The dimensions of a search space: ranges, fault templates, presets.

The building blocks of :class:`~baliza.verify.closedloop.space.SearchSpace`
(:mod:`.space`): :class:`Interval` (one float dimension), :class:`FaultTemplate`
(a searchable sensor fault, :func:`fault_template`), the float dimensions
(:data:`FLOAT_DIMS`), the presets' expressions (:data:`PRESETS`) and
:class:`SpaceError`, the error every part of a space raises. Re-exported from
:mod:`.space`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from baliza.sim.errors import FaultSpecError
from baliza.sim.faults import search_fault


class SpaceError(ValueError):
    """A bad search space (file, option or range); the CLI exits 2.

    ``path`` is where in the space data the problem is (keys and list indices;
    empty: unknown or the whole document), so
    :func:`~baliza.verify.closedloop.spacefile.load_space` can give the
    file's line and column.
    """

    def __init__(self, message: str, path: tuple[str | int, ...] = ()) -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class Interval:
    """A closed range ``[lo, hi]``; ``lo == hi`` fixes the dimension."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            raise SpaceError(f"range bounds must be finite, got [{self.lo}, {self.hi}]")
        if self.hi < self.lo:
            raise SpaceError(f"empty range [{self.lo}, {self.hi}]")

    @property
    def fixed(self) -> bool:
        """True when the range is a single value."""
        return self.lo == self.hi

    def at(self, u: float) -> float:
        """The value at fraction ``u`` in ``[0, 1]`` of the range."""
        if self.fixed:
            return self.lo
        return min(self.hi, max(self.lo, self.lo + u * (self.hi - self.lo)))

    def to_json(self) -> list[float]:
        return [self.lo, self.hi]


@dataclass(frozen=True)
class FaultTemplate:
    """A kind of sensor fault the search may inject, with its parameter range.

    Attributes
    ----------
    kind : str
        Fault kind of :mod:`sim.faults`.
    sensors : tuple of str
        Sensors it may hit.
    value : Interval or None
        Range of the fault value (unit of :mod:`sim.faults`: mm, rad, s, or a
        probability); ``None`` for ``dropout``.
    name : str
        The canonical search name (``KIND`` or ``SENSOR:KIND``).
    """

    kind: str
    sensors: tuple[str, ...]
    value: Interval | None
    name: str = ""

    def spec(self, sensor: str, value: float | None, t0: float, t1: float) -> str:
        """The fault spec string (``sim.faults`` syntax) for generated parameters."""
        body = self.kind if value is None else f"{self.kind}={float(value)!r}"
        return f"{sensor}:{body}@{float(t0)!r}-{float(t1)!r}"


@functools.lru_cache(maxsize=256)
def fault_template(name: str) -> FaultTemplate:
    """The template of search fault ``name`` (:func:`sim.faults.search_fault`).

    Raises
    ------
    SpaceError
        An unknown name (with a suggestion) or one the search cannot draw.
    """
    try:
        sf = search_fault(name)
    except FaultSpecError as exc:
        raise SpaceError(exc.reason) from None
    value = None if sf.value_range is None else Interval(*sf.value_range)
    return FaultTemplate(sf.kind, sf.sensors, value, sf.name)


#: The menu of the ``faults`` preset: canonical name -> template.
FAULT_MENU: Mapping[str, FaultTemplate] = {
    t.name: t for t in map(fault_template, ("dropout", "stuck", "spike", "bias", "heading:bias",
                                             "latency", "odometer:drift"))}

#: Shortest and longest window of a generated fault [s].
FAULT_DURATION = Interval(0.2, 10.0)

#: Float dimensions, in the order of the unit-cube encoding, with the ``World.paper``
#: value meaning "absent" (omitted from the replay command).
FLOAT_DIMS: Mapping[str, float | None] = {
    "d": None,
    "p": None,
    "start_offset": math.nan,   # NaN: World.paper's default L / 2
    "start_lateral": 0.0,
    "start_heading": 0.0,
    "kerb_gap": 50.0,
    "rear_dy": 0.0,
    "rear_dphi": 0.0,
    "front_dy": 0.0,
    "front_dphi": 0.0,
}

#: Expressions of the presets, evaluated over the table's constants.
PRESETS: Mapping[str, Mapping[str, Any]] = {
    "paper": {
        "d": ["0.15 * W", "0.40 * W"],
        "p": ["p_min", "2 * L"],
    },
    "wide": {
        "d": ["0.15 * W", "0.40 * W"],
        "p": ["p_min", "2 * L"],
        "start_offset": ["0.25 * L", "0.75 * L"],
        "start_lateral": [-10, 10],
        "start_heading": ["-0.5 deg", "0.5 deg"],
        "kerb_gap": [30, 100],
        "rear_dy": [-10, 10],
        "rear_dphi": ["-1 deg", "1 deg"],
        "front_dy": [-10, 10],
        "front_dphi": ["-1 deg", "1 deg"],
        "noise": [False, True],
        "seed": [0, 65535],
    },
}
PRESETS = {**PRESETS, "faults": {**PRESETS["wide"], "faults": list(FAULT_MENU),
                                 "max_faults": 1}}

SPACE_KEYS: tuple[str, ...] = (*FLOAT_DIMS, "noise", "seed", "faults", "max_faults",
                               "fault_time", "preset")


__all__ = ["FAULT_DURATION", "FAULT_MENU", "FLOAT_DIMS", "PRESETS", "SPACE_KEYS",
           "FaultTemplate", "Interval", "SpaceError", "fault_template"]
