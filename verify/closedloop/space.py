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

The building blocks live in sibling modules, re-exported here: :mod:`.dimensions`
(:class:`Interval`, fault templates, :data:`FLOAT_DIMS`, :data:`PRESETS`,
:class:`SpaceError`), :mod:`.entries` (the entries of a space and ``--range``
options) and :mod:`.spacefile` (space files: :func:`load_space`,
:func:`space_from_data`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from baliza.rules.model import Table
from baliza.verify.closedloop.dimensions import (
    FAULT_DURATION,
    FAULT_MENU,
    FLOAT_DIMS,
    PRESETS,
    SPACE_KEYS,
    FaultTemplate,
    Interval,
    SpaceError,
    fault_template,
)
from baliza.verify.closedloop.entries import parse_entries, parse_range_option
from baliza.verify.closedloop.spacefile import (
    MAX_BYTES,
    MAX_DEPTH,
    MAX_NUMBER_CHARS,
    Locator,
    load_space,
    space_from_data,
)
from baliza.verify.closedloop.world import Scenario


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
        changes = parse_entries(items, table, source)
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


def preset_space(name: str, table: Table) -> SearchSpace:
    """The named preset of :data:`PRESETS` for ``table``'s constants."""
    if name not in PRESETS:
        raise SpaceError(f"unknown space preset {name!r}; one of {', '.join(PRESETS)}")
    entries = parse_entries(PRESETS[name], table, f"preset {name}")
    try:
        return SearchSpace(preset=name, **entries)
    except SpaceError as exc:
        raise SpaceError(f"preset {name} for table {table.id}: {exc}") from None


__all__ = ["FAULT_DURATION", "FAULT_MENU", "FLOAT_DIMS", "MAX_BYTES", "MAX_DEPTH",
           "MAX_NUMBER_CHARS", "PRESETS", "SPACE_KEYS", "FaultTemplate", "Interval", "Locator",
           "SearchSpace", "SpaceError", "fault_template", "load_space", "parse_range_option",
           "preset_space", "space_from_data"]
