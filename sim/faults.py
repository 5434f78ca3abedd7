"""Sensor fault injection, per sensor and time window: the one fault vocabulary.

:data:`FAULT_KINDS` defines the fault kinds, their parameter and its units, once,
for everything that names a fault: ``baliza sim/manual/drive --fault SPEC``, the
``faults:`` list of a scenario file (:mod:`sim.scenario`) and the fault menu of a
``baliza search`` space (:func:`search_fault`, used by
:mod:`verify.closedloop.space`). :func:`describe_faults` is the text the
``--help`` of those commands prints.

Spec syntax (one fault per spec; several separated by ``;`` or ``,``)::

    SENSOR:KIND[=VALUE][@T0-T1]

``SENSOR``
    ``SF1 SF2 SF3 SR1 SR2 SR3 heading odometer`` or a group: ``SF*`` (front
    beams), ``SR*`` (rear beams), ``S*`` (all six beams), ``*`` (everything).
``KIND`` and ``VALUE``
    ``dropout`` (alias ``nan``): no return (NaN).
    ``stuck[=V]``: the reading is ``V`` (or, without ``V``, held at its value
    when the window opens).
    ``spike=P``: with probability ``P`` per reading (``0.05`` or ``5%``), a
    random value: uniform over the laser range for beams, uniform heading in
    (-pi, pi] for the compass, a uniform offset of +-1000 mm for the odometer.
    ``bias=V``: adds ``V``. ``drift=V``: adds ``V * (t - T0)`` (``V`` per s).
    ``latency=T``: the reading is the one of ``T`` seconds earlier (NaN before).
``VALUE`` units
    beams and odometer: ``mm`` (default), ``cm``, ``m``; heading: ``rad``
    (default) or ``deg``; drift takes the same units, ``/s`` optional;
    latency: ``s`` (default) or ``ms``. Values must be finite.
``@T0-T1``
    Active for ``T0 <= t < T1`` [s]; ``@T0-`` or ``@T0`` is open-ended,
    ``@-T1`` starts at 0; no window means the whole run.

Examples: ``SF1:dropout@2.0-3.5``, ``SR3:stuck=150@4-6``,
``heading:bias=2deg@0-``, ``SF3:spike=0.05``, ``SR1:latency=0.3``.

A search space names faults without value and window (the search draws them,
value within the kind's search range for the sensor): ``KIND`` (on the kind's
default search sensors) or ``SENSOR:KIND``; the older names ``beam-bias``,
``heading-bias`` and ``odometer-drift`` are kept (:data:`SEARCH_ALIASES`).

Order of application per reading: latency, then bias and drift, then the
replacing faults (stuck, spike, dropout) in spec order; beam readings are then
clipped into the laser range and the heading wrapped to (-pi, pi].
"""

from __future__ import annotations

import bisect
import difflib
import math
import re
import textwrap
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from baliza.sim.errors import FaultSpecError
from baliza.sim.protocol import BEAMS, READING_KEYS

GROUPS: dict[str, tuple[str, ...]] = {
    "SF*": ("SF1", "SF2", "SF3"),
    "SR*": ("SR1", "SR2", "SR3"),
    "S*": BEAMS,
    "*": READING_KEYS,
}
_LENGTH_UNITS = {"": 1.0, "mm": 1.0, "cm": 10.0, "m": 1000.0}
_ANGLE_UNITS = {"": 1.0, "rad": 1.0, "deg": math.pi / 180.0}
_TIME_UNITS = {"": 1.0, "s": 1.0, "ms": 1e-3}
_PROB_UNITS = {"": 1.0, "%": 0.01}
_DEG = math.pi / 180.0


def sensor_class(sensor: str) -> str:
    """``"beam"`` (SF1 .. SR3), ``"heading"`` or ``"odometer"``: what sets a value's unit."""
    return "beam" if sensor in BEAMS else sensor


@dataclass(frozen=True)
class FaultKind:
    """One kind of sensor fault: its parameter, units and search range.

    Attributes
    ----------
    name : str
    value : {"none", "optional", "required"}
        Whether ``KIND=VALUE`` takes a value.
    meaning : str
        What the fault does (help text).
    units : mapping
        Sensor class (:func:`sensor_class`) -> accepted units -> factor to the
        base unit (mm, rad, mm/s, rad/s, s or a probability); ``""`` is a bare
        number. Empty for ``dropout``.
    base_units : mapping
        Sensor class -> the base unit's name (help text).
    search_range : mapping
        Sensor class -> ``(lo, hi)`` [base units] the search draws the value
        from; a class missing here cannot be searched with a value.
    search_sensors : tuple of str
        The sensors a bare ``KIND`` in a search space hits.
    aliases : tuple of str
        Other spellings of the kind in specs.
    param : str
        The letter of the value in help texts (``V``, ``P``, ``T``).
    unit_help : str
        The units, in words (help text).
    """

    name: str
    value: str
    meaning: str
    units: Mapping[str, Mapping[str, float]]
    base_units: Mapping[str, str]
    search_range: Mapping[str, tuple[float, float]]
    search_sensors: tuple[str, ...]
    aliases: tuple[str, ...] = ()
    param: str = "V"
    unit_help: str = ""


_SEARCHED_BEAMS = ("SF1", "SR1", "SF3", "SR3")
_LEN = {"beam": _LENGTH_UNITS, "heading": _ANGLE_UNITS, "odometer": _LENGTH_UNITS}
_LEN_NAMES = {"beam": "mm", "heading": "rad", "odometer": "mm"}
_ANY = ("beam", "heading", "odometer")

_LEN_HELP = "mm (default), cm or m on beams and odometer; rad (default) or deg on heading"

#: The fault kinds (the one vocabulary of ``--fault``, scenario files and search spaces).
FAULT_KINDS: Mapping[str, FaultKind] = {
    "dropout": FaultKind(
        "dropout", "none", "no return: the reading is NaN", {}, {}, {}, _SEARCHED_BEAMS,
        aliases=("nan", "noreturn", "no_return")),
    "stuck": FaultKind(
        "stuck", "optional", "the reading is V (without V: held at its value when the window "
        "opens)", _LEN, _LEN_NAMES, {"beam": (20.0, 4000.0), "heading": (-math.pi, math.pi)},
        _SEARCHED_BEAMS, unit_help=_LEN_HELP),
    "spike": FaultKind(
        "spike", "required", "with probability P per reading, a random value (beams: over the "
        "laser range; heading: any; odometer: an offset of up to 1000 mm)",
        dict.fromkeys(_ANY, _PROB_UNITS), dict.fromkeys(_ANY, "probability"),
        dict.fromkeys(_ANY, (0.0, 0.2)), _SEARCHED_BEAMS, param="P",
        unit_help="[0, 1], or a percentage (5%)"),
    "bias": FaultKind(
        "bias", "required", "adds V", _LEN, _LEN_NAMES,
        {"beam": (-30.0, 30.0), "heading": (-3 * _DEG, 3 * _DEG), "odometer": (-100.0, 100.0)},
        _SEARCHED_BEAMS, unit_help=_LEN_HELP),
    "drift": FaultKind(
        "drift", "required", "adds V * (t - T0): V per second", _LEN,
        {"beam": "mm/s", "heading": "rad/s", "odometer": "mm/s"},
        {"beam": (-20.0, 20.0), "heading": (-1 * _DEG, 1 * _DEG), "odometer": (-20.0, 20.0)},
        ("odometer",), unit_help="mm/s (default), cm/s or m/s on beams and odometer; rad/s "
        "(default) or deg/s on heading (the '/s' may be left out)"),
    "latency": FaultKind(
        "latency", "required", "the reading of T seconds earlier (NaN before)",
        dict.fromkeys(_ANY, _TIME_UNITS), dict.fromkeys(_ANY, "s"),
        dict.fromkeys(_ANY, (0.0, 0.5)), ("SF1", "SR1", "SR3", "heading"), param="T",
        unit_help="s (default) or ms"),
}
KINDS: tuple[str, ...] = tuple(FAULT_KINDS)
_ALIASES = {a: k.name for k in FAULT_KINDS.values() for a in k.aliases}

#: Older search-menu names, kept: name -> the search fault it means.
SEARCH_ALIASES: Mapping[str, str] = {
    "beam-bias": "bias",
    "heading-bias": "heading:bias",
    "odometer-drift": "odometer:drift",
}

_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_UNUM = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_VALUE_RE = re.compile(rf"^\s*(?P<num>{_NUM})\s*(?P<unit>[a-z%]*)\s*(?P<per>/\s*s)?\s*$")
_TIME_RE = re.compile(rf"^\s*(?P<num>{_NUM})?\s*s?\s*$")


def _did_you_mean(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _sensors_of(spec: str, text: str) -> tuple[str, ...]:
    """The sensors named by ``text`` (a reading key, any case, or a group)."""
    if text in GROUPS:
        return GROUPS[text]
    names = {k.lower(): k for k in READING_KEYS}
    if text.lower() not in names:
        allowed = ", ".join((*READING_KEYS, *GROUPS))
        raise FaultSpecError(spec, f"unknown sensor {text!r} (one of {allowed})"
                             + _did_you_mean(text, (*READING_KEYS, *GROUPS)))
    return (names[text.lower()],)


def _kind_of(spec: str, text: str) -> str:
    kind = text.strip().lower()
    kind = _ALIASES.get(kind, kind)
    if kind not in FAULT_KINDS:
        raise FaultSpecError(spec, f"unknown fault kind {text.strip()!r} (one of "
                             f"{', '.join(KINDS)})" + _did_you_mean(kind, KINDS))
    return kind


def describe_faults(width: int = 79) -> str:
    """The fault vocabulary as help text (what ``--help`` of sim and search prints)."""
    def para(first: str, text: str, indent: int = 2, hang: int = 13) -> list[str]:
        return textwrap.wrap(text, width, initial_indent=" " * indent + first.ljust(hang - indent),
                             subsequent_indent=" " * hang)

    out = ["fault specs (--fault, a scenario's faults:): SENSOR:KIND[=VALUE][@T0-T1]",
           "  several: repeat --fault, or separate the specs by ';' or ','"]
    out += para("SENSOR", " ".join(READING_KEYS) + ", or a group: SF* SR* (front, rear "
                "beams), S* (all beams), * (everything)")
    for k in FAULT_KINDS.values():
        head = k.name + {"none": "", "optional": f"[={k.param}]"}.get(k.value, f"={k.param}")
        alias = f" (alias: {k.aliases[0]})" if k.aliases else ""
        units = f"; {k.param} in {k.unit_help}" if k.unit_help else ""
        out += para(head, k.meaning + alias + units)
    out += para("@T0-T1", "active for T0 <= t < T1 [s]; @T0- (or @T0) open-ended, @-T1 from "
                "0; no window: the whole run. Values and times must be finite.")
    out += para("e.g.", "SF1:dropout@2-3.5  SR3:stuck=150@4-6  heading:bias=2deg  SF*:spike=5% "
                " SR1:latency=300ms@1  odometer:drift=5mm/s@10-")
    return "\n".join(out)


def _range_text(kind: FaultKind, cls: str) -> str:
    lo, hi = kind.search_range[cls]
    unit = kind.base_units[cls]
    if unit.startswith("rad"):
        lo, hi, unit = math.degrees(lo), math.degrees(hi), unit.replace("rad", "deg")
    return f"[{lo:g}, {hi:g}]" + ("" if unit == "probability" else f" {unit}")


def describe_search_faults(width: int = 79) -> str:
    """How a search space names faults (``search --help``)."""
    kinds = []
    for k in FAULT_KINDS.values():
        by_text: dict[str, list[str]] = {}
        for c in k.search_range:
            by_text.setdefault(_range_text(k, c), []).append(c)
        ranges = ", ".join(
            f"{t} on " + ("any sensor" if len(cs) == len(_ANY) else
                          "/".join("beams" if c == "beam" else c for c in cs))
            for t, cs in by_text.items())
        kinds.append(f"{k.name} (on {','.join(k.search_sensors)}"
                     + (f"; {k.param} in {ranges}" if ranges else "") + ")")
    text = ("search faults: KIND or SENSOR:KIND, the vocabulary of --fault without value and "
            "window (the search draws the value within the kind's range for the sensor, and "
            "the window); a bare KIND hits its default sensors: " + "; ".join(kinds)
            + ". Older names: " + ", ".join(f"{a} = {b}" for a, b in SEARCH_ALIASES.items()))
    return "\n".join(textwrap.wrap(text, width, subsequent_indent="  ",
                                   break_on_hyphens=False))


@dataclass(frozen=True)
class SearchFault:
    """A fault a search may inject: the kind, the sensors, the value range.

    Attributes
    ----------
    name : str
        Canonical name (``KIND`` or ``SENSOR:KIND``).
    kind : str
    sensors : tuple of str
    value_range : tuple of float or None
        ``(lo, hi)`` in the kind's base unit for these sensors; ``None`` for
        ``dropout``.
    """

    name: str
    kind: str
    sensors: tuple[str, ...]
    value_range: tuple[float, float] | None


def search_fault(name: str) -> SearchFault:
    """The search fault named ``name`` (``KIND``, ``SENSOR:KIND`` or a :data:`SEARCH_ALIASES`).

    Raises
    ------
    FaultSpecError
        Unknown names (with a suggestion), a value or a window (the search
        draws them), sensors whose values have different units, or a sensor
        without a search range for the kind.
    """
    text = SEARCH_ALIASES.get(name.strip(), name.strip())
    if "=" in text or "@" in text:
        bare = re.split(r"[=@]", text, maxsplit=1)[0]
        raise FaultSpecError(name, f"{name!r}: a search fault is KIND or SENSOR:KIND; the "
                             f"search draws the value and the window (write {bare!r})")
    if ":" in text:
        sensor_txt, kind_txt = (x.strip() for x in text.split(":", 1))
        sensors = _sensors_of(name, sensor_txt)
        kind = _kind_of(name, kind_txt)
        canonical = f"{sensor_txt if sensor_txt in GROUPS else sensors[0]}:{kind}"
    else:
        if text.lower() not in FAULT_KINDS and text.lower() not in _ALIASES:
            raise FaultSpecError(name, f"unknown fault {name!r}; a search fault is KIND or "
                                 f"SENSOR:KIND with KIND one of {', '.join(KINDS)} (or one of "
                                 f"{', '.join(SEARCH_ALIASES)})"
                                 + _did_you_mean(text, (*KINDS, *SEARCH_ALIASES)))
        kind = _kind_of(name, text)
        sensors = FAULT_KINDS[kind].search_sensors
        canonical = kind
    fk = FAULT_KINDS[kind]
    if fk.value == "none":
        return SearchFault(canonical, kind, sensors, None)
    ranges = {sensor_class(s): fk.search_range.get(sensor_class(s)) for s in sensors}
    missing = [c for c, r in ranges.items() if r is None]
    if missing:
        have = ", ".join(fk.search_range) or "none"
        raise FaultSpecError(name, f"{name!r}: {kind} has no search range for {missing[0]} "
                             f"(searchable on: {have})")
    distinct = set(ranges.values())
    if len(distinct) > 1:
        units = ", ".join(f"{c} {fk.base_units[c]}" for c in ranges)
        raise FaultSpecError(name, f"the sensors of {name!r} take {kind} values in different "
                             f"units ({units}): name one class, e.g. "
                             f"{', '.join(f'{g}:{kind}' for g in ('S*', 'heading', 'odometer'))}")
    (rng,) = distinct
    assert rng is not None
    return SearchFault(canonical, kind, sensors, rng)


@dataclass(frozen=True)
class Fault:
    """One fault on one sensor in one time window.

    Attributes
    ----------
    sensor : str
        Reading key (``SF1`` .. ``SR3``, ``heading``, ``odometer``).
    kind : str
        One of :data:`KINDS`.
    value : float or None
        Kind parameter in SI-of-the-project units: mm (beams, odometer) or rad
        (heading) for ``stuck`` and ``bias``, the same per second for
        ``drift``, a probability for ``spike``, seconds for ``latency``;
        ``None`` for ``dropout`` and a holding ``stuck``.
    t0, t1 : float
        Active window ``t0 <= t < t1`` [s].
    spec : str
        The spec text it came from (for messages).
    """

    sensor: str
    kind: str
    value: float | None = None
    t0: float = 0.0
    t1: float = math.inf
    spec: str = ""

    def __post_init__(self) -> None:
        if self.sensor not in READING_KEYS:
            raise FaultSpecError(self.spec or self.sensor, f"unknown sensor {self.sensor!r}")
        if self.kind not in KINDS:
            raise FaultSpecError(self.spec or self.kind, f"unknown fault kind {self.kind!r}")
        if not (self.t0 >= 0 and self.t1 > self.t0):
            raise FaultSpecError(self.spec, f"empty or negative window [{self.t0}, {self.t1})")

    def active(self, t: float) -> bool:
        """True when the fault acts at time ``t`` [s]."""
        return self.t0 <= t < self.t1


def _parse_value(spec: str, sensor: str, kind: str, text: str | None) -> float | None:
    """``VALUE`` of ``kind`` on ``sensor`` in the base unit (:data:`FAULT_KINDS`)."""
    fk = FAULT_KINDS[kind]
    if fk.value == "none":
        if text is not None:
            raise FaultSpecError(spec, f"{kind} takes no value")
        return None
    if text is None:
        if fk.value == "optional":
            return None
        raise FaultSpecError(spec, f"{kind} needs a value, e.g. {kind}=...")
    m = _VALUE_RE.match(text)
    if m is None:
        raise FaultSpecError(spec, f"cannot read value {text!r}")
    num = float(m["num"])
    unit = m["unit"]
    if m["per"] is not None and kind != "drift":
        raise FaultSpecError(spec, "'/s' is only meaningful for drift")
    cls = sensor_class(sensor)
    table = fk.units[cls]
    if unit not in table:
        if kind == "spike":
            raise FaultSpecError(spec, f"spike takes a probability, not {unit!r}")
        if kind == "latency":
            raise FaultSpecError(spec, f"latency unit {unit!r} (use s or ms)")
        allowed = ", ".join(u for u in table if u)
        raise FaultSpecError(spec, f"unit {unit!r} not valid for {sensor} (use {allowed})")
    value = num * table[unit]
    if not math.isfinite(value):
        raise FaultSpecError(spec, f"value {text.strip()!r} is not finite")
    if kind == "spike" and not 0.0 <= value <= 1.0:
        raise FaultSpecError(spec, f"spike probability {value} not in [0, 1]")
    if kind == "latency" and value < 0:
        raise FaultSpecError(spec, "latency must be >= 0")
    return value


def _parse_time(spec: str, text: str, default: float) -> float:
    m = _TIME_RE.match(text)
    if m is None:
        raise FaultSpecError(spec, f"cannot read time {text!r}")
    if m["num"] is None:
        return default
    value = float(m["num"])
    if not math.isfinite(value) or value < 0:
        raise FaultSpecError(spec, f"time {text!r} must be finite and >= 0")
    return value


def _spec_hint(text: str) -> str:
    """A "did you mean" for a spec without ``SENSOR:`` (a search name or a bare kind)."""
    head = re.split(r"[=@]", text, maxsplit=1)[0].strip()
    tail = text[len(head):] if text.startswith(head) else ""
    if head in SEARCH_ALIASES and ":" in SEARCH_ALIASES[head]:
        return f"; did you mean {SEARCH_ALIASES[head] + tail!r}?"
    kind = _ALIASES.get(head.lower(), head.lower())
    if head in SEARCH_ALIASES:
        kind = SEARCH_ALIASES[head]
    if kind in FAULT_KINDS:
        return (f"; did you mean {FAULT_KINDS[kind].search_sensors[0] + ':' + kind + tail!r}"
                " (or another SENSOR)?")
    return ""


def parse_fault(spec: str) -> tuple[Fault, ...]:
    """Parse one spec string into faults (several when the sensor is a group).

    Parameters
    ----------
    spec : str
        E.g. ``"SR3:stuck=150@4-6"``.

    Returns
    -------
    tuple of Fault

    Raises
    ------
    FaultSpecError
        With the spec and the reason.
    """
    text = spec.strip()
    if ":" not in text:
        raise FaultSpecError(spec, "expected SENSOR:KIND[=VALUE][@T0-T1]" + _spec_hint(text))
    sensor_txt, rest = text.split(":", 1)
    sensors = _sensors_of(spec, sensor_txt.strip())
    window = None
    if "@" in rest:
        rest, window = rest.split("@", 1)
    value_txt: str | None = None
    if "=" in rest:
        kind_txt, value_txt = rest.split("=", 1)
    else:
        kind_txt = rest
    kind = _kind_of(spec, kind_txt)
    t0, t1 = 0.0, math.inf
    if window is not None:
        m = re.match(rf"^\s*({_UNUM}s?)?\s*(?:-\s*({_UNUM}s?)?)?\s*$", window)
        if m is None or (m.group(1) is None and m.group(2) is None):
            raise FaultSpecError(spec, f"cannot read window {window!r} (use @T0-T1)")
        t0 = _parse_time(spec, m.group(1) or "", 0.0)
        t1 = _parse_time(spec, m.group(2) or "", math.inf)
        if t1 <= t0:
            raise FaultSpecError(spec, f"window end {t1} must be after start {t0}")
    faults = []
    for s in sensors:
        value = _parse_value(spec, s, kind, value_txt.strip() if value_txt is not None else None)
        faults.append(Fault(s, kind, value, t0, t1, text))
    return tuple(faults)


@dataclass(frozen=True)
class FaultSet:
    """An ordered collection of faults.

    Attributes
    ----------
    faults : tuple of Fault
    """

    faults: tuple[Fault, ...] = ()

    @classmethod
    def parse(cls, specs: str | Iterable[str] | None) -> FaultSet:
        """Parse one string (``;``/``,``-separated) or several spec strings.

        Raises
        ------
        FaultSpecError
            On the first bad spec.
        """
        if specs is None:
            return cls()
        items = [specs] if isinstance(specs, str) else list(specs)
        out: list[Fault] = []
        for item in items:
            for part in re.split(r"[;,]", item):
                if part.strip():
                    out.extend(parse_fault(part))
        return cls(tuple(out))

    def __bool__(self) -> bool:
        return bool(self.faults)

    def __len__(self) -> int:
        return len(self.faults)


class FaultInjector:
    """Applies a :class:`FaultSet` to readings during one run (stateful).

    Parameters
    ----------
    faults : FaultSet or iterable of Fault
    rng : numpy.random.Generator
        Source of spike randomness (the run's single generator).
    range_min, range_max : float
        Laser range [mm] for clipping and spike values.
    """

    def __init__(
        self,
        faults: FaultSet | Iterable[Fault],
        rng: np.random.Generator,
        range_min: float = 20.0,
        range_max: float = 4000.0,
    ) -> None:
        self.faults = faults.faults if isinstance(faults, FaultSet) else tuple(faults)
        self.rng = rng
        self.range_min = range_min
        self.range_max = range_max
        self._needs_history = any(f.kind == "latency" for f in self.faults)
        self.reset()

    def reset(self) -> None:
        """Forget held values and the latency history."""
        self._held: dict[int, float] = {}
        self._hist_t: list[float] = []
        self._hist_v: list[dict[str, float]] = []

    def _delayed(self, sensor: str, t: float, tau: float) -> float:
        i = bisect.bisect_right(self._hist_t, t - tau + 1e-9) - 1
        return self._hist_v[i][sensor] if i >= 0 else math.nan

    def apply(self, readings: Mapping[str, float], t: float) -> dict[str, float]:
        """Faulty copy of ``readings`` at time ``t`` [s]."""
        clean = dict(readings)
        if self._needs_history:
            self._hist_t.append(t)
            self._hist_v.append(clean)
        out = dict(clean)
        active = [(i, f) for i, f in enumerate(self.faults) if f.active(t) and f.sensor in out]
        for _, f in active:
            if f.kind == "latency":
                out[f.sensor] = self._delayed(f.sensor, t, f.value or 0.0)
        for _, f in active:
            if f.kind == "bias":
                out[f.sensor] += f.value or 0.0
            elif f.kind == "drift":
                out[f.sensor] += (f.value or 0.0) * (t - f.t0)
        for i, f in active:
            if f.kind == "dropout":
                out[f.sensor] = math.nan
            elif f.kind == "stuck":
                if f.value is not None:
                    out[f.sensor] = f.value
                else:
                    out[f.sensor] = self._held.setdefault(i, out[f.sensor])
            elif f.kind == "spike":
                if float(self.rng.random()) < (f.value or 0.0):
                    out[f.sensor] = self._spike(f.sensor, out[f.sensor])
        for key in BEAMS:
            if key in out and math.isfinite(out[key]):
                out[key] = min(max(out[key], self.range_min), self.range_max)
        h = out.get("heading")
        if h is not None and math.isfinite(h):
            out["heading"] = math.pi - ((math.pi - h) % (2 * math.pi))
        return out

    def _spike(self, sensor: str, current: float) -> float:
        if sensor in BEAMS:
            return float(np.round(self.rng.uniform(self.range_min, self.range_max)))
        if sensor == "heading":
            return math.pi - float(self.rng.uniform(0.0, 2 * math.pi))
        return current + float(self.rng.uniform(-1000.0, 1000.0))
