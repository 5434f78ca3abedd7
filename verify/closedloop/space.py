"""The space ``baliza search`` explores: ranges of the closed-loop scenario.

A :class:`SearchSpace` is a frozen dataclass of ranges, one per dimension of
:class:`verify.closedloop.Scenario`. It is built from a preset
(:data:`PRESETS`: ``paper``, ``wide``, ``faults``), then optionally overridden
from a YAML/JSON file (:func:`load_space`) and from ``--range NAME=LO,HI``
options (:func:`SearchSpace.with_ranges`). Range bounds may be expressions over
the table's constants (``p_min``, ``2 * L``, ``0.15 * W``, ``1 deg``) so a
space file is portable between vehicles.

The same space is sampled three ways:

* :meth:`SearchSpace.strategy` -- a hypothesis strategy (shrinks towards the
  simplest values: offsets to 0, no noise, seed 0, no faults, the low end of
  ``d`` and ``p``);
* :meth:`SearchSpace.decode` -- a point of the unit cube ``[0, 1]^n`` to
  values, for the uniform-random baseline and the optimisation-guided search;
* :meth:`SearchSpace.scenario` -- values to the :class:`Scenario` that is
  simulated and printed as a ``baliza sim`` replay command.

Dimensions (units mm, rad, s):

``d``, ``p``
    Lateral distance and gap length of the paper layout. Default (the paper's
    section 5): ``d`` in ``[0.15 W, 0.40 W]``, ``p`` in ``[p_min, 2 L]``.
``start_offset``
    Longitudinal start: how far the front bumper starts ahead of the rear
    car's rear bumper (``World.paper``; default ``L / 2``, absent).
``start_lateral``, ``start_heading``
    Start-pose offsets (``+y`` towards the road; counter-clockwise).
``kerb_gap``
    Parked cars' right sides to the kerb (default 50, absent).
``rear_dy``, ``rear_dphi``, ``front_dy``, ``front_dphi``
    Misalignment of the parked cars (lateral towards the road, heading).
``noise``
    Which of ``false`` / ``true`` may be chosen; ``seed`` the range of run seeds
    (used only with noise or random spikes).
``faults``
    Search faults in the simulator's one fault vocabulary
    (:func:`sim.faults.search_fault`): ``KIND`` (on the kind's default sensors)
    or ``SENSOR:KIND``, e.g. ``dropout``, ``heading:bias``, ``SF*:stuck``; the
    older ``beam-bias``, ``heading-bias``, ``odometer-drift`` still work. Up to
    ``max_faults`` faults per run, each with a generated sensor, value (within
    the kind's search range for the sensor) and window inside ``fault_time``.
    :data:`FAULT_MENU` is the menu of the ``faults`` preset.

Speed scaling is not a dimension: the speeds are parameters of the table
(``v_search``, ``v_slow``), evaluated at load time, and ``baliza sim`` has no
way to override them, so a scaled run could not be replayed by command.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baliza.rules.errors import Loc, RuleError
from baliza.rules.evaluate import compile_scalar
from baliza.rules.expr import Symbol, parse_expr
from baliza.rules.model import Table
from baliza.sim.errors import FaultSpecError
from baliza.sim.faults import search_fault
from baliza.verify.closedloop.world import Scenario


class SpaceError(ValueError):
    """A bad search space (file, option or range); the CLI exits 2.

    ``path`` is where in the space data the problem is (keys and list indices;
    empty: unknown or the whole document), so :func:`load_space` can give the
    file's line and column.
    """

    def __init__(self, message: str, path: tuple[str | int, ...] = ()) -> None:
        super().__init__(message)
        self.path = path


#: Largest space file read [bytes].
MAX_BYTES = 1_000_000
#: Deepest nesting of lists and maps in a JSON space file (YAML: ``rules.yamlnode``).
MAX_DEPTH = 40
#: Longest number literal in a JSON space file [characters].
MAX_NUMBER_CHARS = 400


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


@dataclass(frozen=True)
class SearchSpace:
    """Ranges of every scenario dimension (see the module docstring).

    Attributes
    ----------
    d, p : Interval
        Paper layout [mm].
    start_offset : Interval or None
        Front bumper ahead of the rear car's rear bumper [mm]; ``None``: ``L / 2``.
    start_lateral, start_heading : Interval
        Start-pose offsets [mm], [rad].
    kerb_gap : Interval
        [mm].
    rear_dy, rear_dphi, front_dy, front_dphi : Interval
        Parked-car misalignment [mm], [rad].
    noise : tuple of bool
        Allowed noise settings.
    seed : tuple of int
        ``(lo, hi)`` run seeds.
    faults : tuple of str
        Enabled :data:`FAULT_MENU` entries.
    max_faults : int
        Faults per run at most (0 when ``faults`` is empty).
    fault_time : Interval
        Window starts [s].
    preset : str
        The preset this space was built from (for reports).
    """

    d: Interval
    p: Interval
    start_offset: Interval | None = None
    start_lateral: Interval = Interval(0.0, 0.0)
    start_heading: Interval = Interval(0.0, 0.0)
    kerb_gap: Interval = Interval(50.0, 50.0)
    rear_dy: Interval = Interval(0.0, 0.0)
    rear_dphi: Interval = Interval(0.0, 0.0)
    front_dy: Interval = Interval(0.0, 0.0)
    front_dphi: Interval = Interval(0.0, 0.0)
    noise: tuple[bool, ...] = (False,)
    seed: tuple[int, int] = (0, 0)
    faults: tuple[str, ...] = ()
    max_faults: int = 0
    fault_time: Interval = Interval(0.0, 45.0)
    preset: str = "paper"

    def __post_init__(self) -> None:
        if not self.noise or any(not isinstance(n, bool) for n in self.noise):
            raise SpaceError("noise must be true, false or [false, true]", ("noise",))
        lo, hi = self.seed
        if not (0 <= lo <= hi < 2**32):
            raise SpaceError(f"seed range [{lo}, {hi}] must be within [0, 2**32)", ("seed",))
        names = [fault_template(f).name for f in self.faults]
        if names != list(self.faults):
            # canonical names, so equal spaces compare (and report) equal
            object.__setattr__(self, "faults", tuple(names))
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise SpaceError(f"fault {dup!r} is listed twice", ("faults",))
        if not 0 <= self.max_faults <= 4:
            raise SpaceError("max_faults must be in 0..4", ("max_faults",))
        if self.d.lo <= 0 or self.p.lo <= 0:
            raise SpaceError("d and p must be positive", ("d" if self.d.lo <= 0 else "p",))
        if self.fault_time.lo < 0:
            raise SpaceError("fault_time must be >= 0", ("fault_time",))

    # -- structure -------------------------------------------------------------

    @property
    def n_faults(self) -> int:
        """Fault slots actually searched."""
        return self.max_faults if self.faults else 0

    def interval(self, name: str) -> Interval | None:
        """The range of float dimension ``name`` (``None``: absent)."""
        value: Interval | None = getattr(self, name)
        return value

    def varying(self) -> list[str]:
        """Names of the float dimensions that are not fixed."""
        out = []
        for name in FLOAT_DIMS:
            iv = self.interval(name)
            if iv is not None and not iv.fixed:
                out.append(name)
        return out

    @property
    def n_unit(self) -> int:
        """Dimension of the unit-cube encoding (:meth:`decode`)."""
        return (len(self.varying()) + (len(set(self.noise)) > 1)
                + (self.seed[0] != self.seed[1]) + 6 * self.n_faults)

    def to_json(self) -> dict[str, Any]:
        """The space as plain data (reports, ``--json``)."""
        out: dict[str, Any] = {"preset": self.preset}
        for name in FLOAT_DIMS:
            iv = self.interval(name)
            out[name] = None if iv is None else iv.to_json()
        out["noise"] = list(self.noise)
        out["seed"] = list(self.seed)
        out["faults"] = list(self.faults)
        out["max_faults"] = self.n_faults
        out["fault_time"] = self.fault_time.to_json()
        return out

    def describe(self) -> str:
        """One line per searched dimension, for humans."""
        parts = []
        for name in FLOAT_DIMS:
            iv = self.interval(name)
            if iv is None:
                continue
            unit = "rad" if name.endswith(("heading", "dphi")) else "mm"
            if iv.fixed:
                if name in ("d", "p") or iv.lo != FLOAT_DIMS[name]:
                    parts.append(f"{name} = {iv.lo:g} {unit}")
            else:
                parts.append(f"{name} in [{iv.lo:g}, {iv.hi:g}] {unit}")
        parts.append("noise " + ("off" if self.noise == (False,) else
                                 "on" if self.noise == (True,) else "off/on"))
        if self.seed[0] != self.seed[1]:
            parts.append(f"seed in [{self.seed[0]}, {self.seed[1]}]")
        if self.n_faults:
            parts.append(f"up to {self.n_faults} fault(s) from {', '.join(self.faults)} "
                         f"starting in [{self.fault_time.lo:g}, {self.fault_time.hi:g}] s")
        else:
            parts.append("no faults")
        return f"{self.preset}: " + "; ".join(parts)

    # -- values -> scenario ----------------------------------------------------

    def fixed_values(self) -> dict[str, Any]:
        """Values of the simplest point (every range at its simplest value)."""
        vals: dict[str, Any] = {}
        for name in FLOAT_DIMS:
            iv = self.interval(name)
            if iv is not None:
                vals[name] = _simplest(iv)
        vals["noise"] = False if False in self.noise else True
        vals["seed"] = self.seed[0]
        vals["faults"] = ()
        return vals

    def scenario(self, values: Mapping[str, Any], *, dt: float = 0.02,
                 t_max: float = 120.0) -> Scenario:
        """The :class:`Scenario` of a point (defaults omitted from ``world``)."""
        v = {**self.fixed_values(), **values}
        world: dict[str, Any] = {}
        for name in ("start_offset", "start_lateral", "start_heading", "kerb_gap"):
            if name in v and not _is_default(name, float(v[name])):
                world[name] = float(v[name])
        for car in ("rear", "front"):
            dy, dphi = float(v.get(f"{car}_dy", 0.0)), float(v.get(f"{car}_dphi", 0.0))
            if dy != 0.0 or dphi != 0.0:
                world[f"{car}_misalign"] = (dy, dphi)
        faults = tuple(v.get("faults", ()))
        random_used = bool(v["noise"]) or any(":spike" in f for f in faults)
        return Scenario(float(v["d"]), float(v["p"]), noise=bool(v["noise"]),
                        seed=int(v["seed"]) if random_used else 0, faults=faults,
                        world=world, dt=dt, t_max=t_max)

    def searched(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The values of the dimensions this space varies (plus ``d`` and ``p``)."""
        keys = ["d", "p", *[k for k in self.varying() if k not in ("d", "p")]]
        if len(set(self.noise)) > 1:
            keys.append("noise")
        if self.seed[0] != self.seed[1]:
            keys.append("seed")
        if self.n_faults:
            keys.append("faults")
        return {k: values[k] for k in keys if k in values}

    # -- hypothesis ------------------------------------------------------------

    def strategy(self) -> Any:
        """A hypothesis strategy of point values (``dict``), shrinking to simple values."""
        from hypothesis import strategies as st

        parts: dict[str, Any] = {}
        for name in FLOAT_DIMS:
            iv = self.interval(name)
            if iv is None:
                continue
            parts[name] = (st.just(iv.lo) if iv.fixed else
                           st.floats(iv.lo, iv.hi, allow_nan=False, allow_infinity=False,
                                     allow_subnormal=False))
        noise = sorted(set(self.noise))  # False first: shrinks to no noise
        parts["noise"] = st.sampled_from(noise) if len(noise) > 1 else st.just(noise[0])
        lo, hi = self.seed
        parts["seed"] = st.integers(lo, hi) if hi > lo else st.just(lo)
        if self.n_faults:
            parts["faults"] = st.lists(self._fault_strategy(), max_size=self.n_faults).map(
                tuple)
        else:
            parts["faults"] = st.just(())
        return st.fixed_dictionaries(parts)

    def _fault_strategy(self) -> Any:
        from hypothesis import strategies as st

        @st.composite
        def one(draw: Any) -> str:
            tpl = fault_template(draw(st.sampled_from(self.faults)))
            sensor = draw(st.sampled_from(tpl.sensors))
            value = None
            if tpl.value is not None:
                value = draw(st.floats(tpl.value.lo, tpl.value.hi, allow_nan=False,
                                       allow_subnormal=False))
            t0 = draw(st.floats(self.fault_time.lo, self.fault_time.hi, allow_nan=False,
                                allow_subnormal=False)) if not self.fault_time.fixed \
                else self.fault_time.lo
            dur = draw(st.floats(FAULT_DURATION.lo, FAULT_DURATION.hi, allow_nan=False,
                                 allow_subnormal=False))
            return tpl.spec(sensor, value, t0, t0 + dur)

        return one()

    # -- unit cube -------------------------------------------------------------

    def decode(self, u: Sequence[float]) -> dict[str, Any]:
        """Point values of ``u`` in ``[0, 1]^n_unit`` (uniform over each range).

        Discrete choices take ``floor(u * n)``; a fault slot is six numbers
        (present, kind, sensor, value, start, duration).
        """
        if len(u) != self.n_unit:
            raise ValueError(f"expected {self.n_unit} unit coordinates, got {len(u)}")
        it = iter(float(min(1.0, max(0.0, x))) for x in u)
        vals = self.fixed_values()
        for name in self.varying():
            iv = self.interval(name)
            assert iv is not None
            vals[name] = iv.at(next(it))
        if len(set(self.noise)) > 1:
            vals["noise"] = next(it) >= 0.5
        lo, hi = self.seed
        if hi > lo:
            vals["seed"] = min(hi, lo + int(next(it) * (hi - lo + 1)))
        faults = []
        for _ in range(self.n_faults):
            present, k, s, val, t0u, du = (next(it) for _ in range(6))
            if present < 0.5:
                continue
            tpl = fault_template(self.faults[_pick(k, len(self.faults))])
            sensor = tpl.sensors[_pick(s, len(tpl.sensors))]
            value = tpl.value.at(val) if tpl.value is not None else None
            t0 = self.fault_time.at(t0u)
            faults.append(tpl.spec(sensor, value, t0, t0 + FAULT_DURATION.at(du)))
        vals["faults"] = tuple(faults)
        return vals

    # -- editing ---------------------------------------------------------------

    def with_ranges(self, items: Mapping[str, Any], table: Table,
                    source: str = "--range") -> SearchSpace:
        """A copy with the given dimensions replaced (values as in a space file)."""
        changes = _parse_entries(items, table, source)
        return dataclasses.replace(self, **changes)


def _pick(u: float, n: int) -> int:
    return min(n - 1, int(u * n))


def _simplest(iv: Interval) -> float:
    return 0.0 if iv.lo <= 0.0 <= iv.hi else iv.lo


def _is_default(name: str, value: float) -> bool:
    default = FLOAT_DIMS[name]
    if default is None:
        return False
    if isinstance(default, float) and math.isnan(default):
        return False  # start_offset given explicitly: always written
    return value == default


# -- building spaces ---------------------------------------------------------------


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


def _parse_entries(items: Mapping[str, Any], table: Table, source: str) -> dict[str, Any]:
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


def preset_space(name: str, table: Table) -> SearchSpace:
    """The named preset of :data:`PRESETS` for ``table``'s constants."""
    if name not in PRESETS:
        raise SpaceError(f"unknown space preset {name!r}; one of {', '.join(PRESETS)}")
    entries = _parse_entries(PRESETS[name], table, f"preset {name}")
    try:
        return SearchSpace(preset=name, **entries)
    except SpaceError as exc:
        raise SpaceError(f"preset {name} for table {table.id}: {exc}") from None


Locator = Callable[[tuple[str | int, ...]], tuple[int, int] | None]


def space_from_data(data: Any, table: Table, source: str = "<space>",
                    locate: Locator | None = None) -> SearchSpace:
    """A space from plain data: an optional ``preset`` plus dimension overrides.

    ``locate`` maps the path of a problem (:attr:`SpaceError.path`) to its
    ``(line, col)`` in the file, so messages read ``FILE:LINE:COL: ...``.
    """
    try:
        if not isinstance(data, dict):
            raise SpaceError(f"{source}: a space file must be a mapping of dimension: range")
        preset = data.get("preset", "paper")
        if not isinstance(preset, str):
            raise SpaceError(f"{source}: preset must be a name", ("preset",))
        try:
            base = preset_space(preset, table)
        except SpaceError as exc:
            raise SpaceError(str(exc), ("preset",)) from None
        try:
            return base.with_ranges(data, table, source)
        except SpaceError:
            raise
        except (TypeError, ValueError) as exc:
            raise SpaceError(f"{source}: {exc}") from None
    except SpaceError as exc:
        raise _located(exc, source, locate) from None


def _located(exc: SpaceError, source: str, locate: Locator | None) -> SpaceError:
    """``exc`` with ``source:line:col: `` in front (``source: `` when the line is unknown)."""
    msg = str(exc)
    prefix = f"{source}: "
    if msg.startswith(prefix):
        msg = msg[len(prefix):]
    where = locate(exc.path) if (locate is not None and exc.path) else None
    if where is None:
        return SpaceError(f"{source}: {msg}", exc.path)
    return SpaceError(f"{source}:{where[0]}:{where[1]}: {msg}", exc.path)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise SpaceError(f"duplicate key {k!r}")
        out[k] = v
    return out


_JSON_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]|\d{' + str(MAX_NUMBER_CHARS + 1) + ",}")


def _clip_digits(msg: str) -> str:
    """``msg`` with runs of more than 40 digits cut (a 5000-digit number echoed back)."""
    return re.sub(r"\d{41,}", lambda m: f"{m.group()[:20]}...({len(m.group())} digits)", msg)


def _line_col(text: str, offset: int) -> tuple[int, int]:
    return text.count("\n", 0, offset) + 1, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _json_prescan(text: str, source: str) -> None:
    """Refuse what ``json.loads`` cannot take (too deep: RecursionError; a huge integer:
    ValueError), with the position."""
    depth = 0
    for m in _JSON_TOKEN.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                line, col = _line_col(text, m.start())
                raise SpaceError(f"{source}:{line}:{col}: lists and maps nested more than "
                                 f"{MAX_DEPTH} deep")
        elif tok in "]}":
            depth -= 1
        elif tok[0].isdigit():
            line, col = _line_col(text, m.start())
            raise SpaceError(f"{source}:{line}:{col}: a number of more than "
                             f"{MAX_NUMBER_CHARS} digits is too long")


def _json_locator(text: str) -> Locator:
    """``path -> (line, col)`` of the value at ``path`` in JSON ``text`` (valid JSON)."""
    decoder = json.JSONDecoder()
    ws = re.compile(r"[ \t\n\r]*")

    def skip(i: int) -> int:
        m = ws.match(text, i)
        return m.end() if m else i

    def locate(path: tuple[str | int, ...]) -> tuple[int, int] | None:
        i = skip(0)
        try:
            for part in path:
                ch = text[i]
                if ch == "{" and isinstance(part, str):
                    i = skip(i + 1)
                    while text[i] != "}":
                        key, j = decoder.raw_decode(text, i)
                        j = skip(skip(j) + 1)  # past ':'
                        if key == part:
                            i = j
                            break
                        _, j = decoder.raw_decode(text, j)
                        j = skip(j)
                        i = skip(j + 1) if text[j] == "," else j
                    else:
                        break
                elif ch == "[" and isinstance(part, int):
                    i = skip(i + 1)
                    for _ in range(part):
                        if text[i] == "]":
                            break
                        _, j = decoder.raw_decode(text, i)
                        j = skip(j)
                        i = skip(j + 1) if text[j] == "," else j
                else:
                    break
        except (IndexError, ValueError, RecursionError):
            return None
        return _line_col(text, i)

    return locate


def load_space(path: str | Path, table: Table) -> SearchSpace:
    """Read a space file (``.json`` or YAML 1.2; duplicate keys rejected).

    Problems are reported as ``FILE:LINE:COL: ...`` where the file has a line for
    them: syntax, nesting deeper than :data:`MAX_DEPTH`, numbers too long or not
    finite (``.inf``, ``NaN``, ``1e999``), unknown dimensions, bad ranges.

    Raises
    ------
    SpaceError
        Unreadable or oversized file, bad syntax, duplicate keys, unknown dimensions,
        bad ranges.
    """
    p = Path(path)
    try:
        if p.stat().st_size > MAX_BYTES:
            raise SpaceError(f"{path}: file larger than {MAX_BYTES:,} bytes")
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpaceError(f"{path}: cannot read: {exc}") from None
    locate: Locator
    if p.suffix.lower() == ".json":
        _json_prescan(text, str(path))
        try:
            data = json.loads(text, object_pairs_hook=_no_duplicates)
        except SpaceError as exc:
            raise SpaceError(f"{path}: {exc}") from None
        except json.JSONDecodeError as exc:
            raise SpaceError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") \
                from None
        except (ValueError, RecursionError) as exc:  # pragma: no cover - the prescan
            raise SpaceError(f"{path}: invalid JSON: {exc}") from None
        locate = _json_locator(text)
    else:
        from baliza.rules.yamlnode import node_at, parse_yaml, to_plain

        try:
            root = parse_yaml(text, str(path))
            data = to_plain(root)
        except RuleError as exc:
            loc = f"{exc.loc}" if exc.loc is not None else str(path)
            raise SpaceError(f"{loc}: {_clip_digits(exc.message)}") from None

        def locate(part: tuple[str | int, ...]) -> tuple[int, int] | None:
            loc = node_at(root, list(part)).loc
            return loc.line, loc.col

    return space_from_data(data, table, str(path), locate)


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


__all__ = ["FAULT_MENU", "FLOAT_DIMS", "PRESETS", "FaultTemplate", "Interval", "SearchSpace",
           "SpaceError", "fault_template", "load_space", "parse_range_option", "preset_space",
           "space_from_data"]
