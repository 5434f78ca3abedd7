"""Sensor fault injection, per sensor and time window, with a spec-string syntax.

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
    latency: ``s`` (default) or ``ms``.
``@T0-T1``
    Active for ``T0 <= t < T1`` [s]; ``@T0-`` or ``@T0`` is open-ended,
    ``@-T1`` starts at 0; no window means the whole run.

Examples: ``SF1:dropout@2.0-3.5``, ``SR3:stuck=150@4-6``,
``heading:bias=2deg@0-``, ``SF3:spike=0.05``, ``SR1:latency=0.3``.

Order of application per reading: latency, then bias and drift, then the
replacing faults (stuck, spike, dropout) in spec order; beam readings are then
clipped into the laser range and the heading wrapped to (-pi, pi].
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from baliza.sim.errors import FaultSpecError
from baliza.sim.protocol import BEAMS, READING_KEYS

KINDS: tuple[str, ...] = ("dropout", "stuck", "spike", "bias", "drift", "latency")
_ALIASES = {"nan": "dropout", "noreturn": "dropout", "no_return": "dropout"}
GROUPS: dict[str, tuple[str, ...]] = {
    "SF*": ("SF1", "SF2", "SF3"),
    "SR*": ("SR1", "SR2", "SR3"),
    "S*": BEAMS,
    "*": READING_KEYS,
}
_LENGTH_UNITS = {"": 1.0, "mm": 1.0, "cm": 10.0, "m": 1000.0}
_ANGLE_UNITS = {"": 1.0, "rad": 1.0, "deg": math.pi / 180.0}
_TIME_UNITS = {"": 1.0, "s": 1.0, "ms": 1e-3}
_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_UNUM = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_VALUE_RE = re.compile(rf"^\s*(?P<num>{_NUM})\s*(?P<unit>[a-z%]*)\s*(?P<per>/\s*s)?\s*$")
_TIME_RE = re.compile(rf"^\s*(?P<num>{_NUM})?\s*s?\s*$")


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
    if kind == "dropout":
        if text is not None:
            raise FaultSpecError(spec, "dropout takes no value")
        return None
    if text is None:
        if kind == "stuck":
            return None
        raise FaultSpecError(spec, f"{kind} needs a value, e.g. {kind}=...")
    m = _VALUE_RE.match(text)
    if m is None:
        raise FaultSpecError(spec, f"cannot read value {text!r}")
    num = float(m["num"])
    unit = m["unit"]
    if m["per"] is not None and kind != "drift":
        raise FaultSpecError(spec, "'/s' is only meaningful for drift")
    if kind == "spike":
        if unit == "%":
            num /= 100.0
        elif unit:
            raise FaultSpecError(spec, f"spike takes a probability, not {unit!r}")
        if not 0.0 <= num <= 1.0:
            raise FaultSpecError(spec, f"spike probability {num} not in [0, 1]")
        return num
    if kind == "latency":
        if unit not in _TIME_UNITS:
            raise FaultSpecError(spec, f"latency unit {unit!r} (use s or ms)")
        value = num * _TIME_UNITS[unit]
        if value < 0:
            raise FaultSpecError(spec, "latency must be >= 0")
        return value
    table = _ANGLE_UNITS if sensor == "heading" else _LENGTH_UNITS
    if unit not in table:
        allowed = ", ".join(u for u in table if u)
        raise FaultSpecError(spec, f"unit {unit!r} not valid for {sensor} (use {allowed})")
    return num * table[unit]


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
        raise FaultSpecError(spec, "expected SENSOR:KIND[=VALUE][@T0-T1]")
    sensor_txt, rest = text.split(":", 1)
    sensor_txt = sensor_txt.strip()
    if sensor_txt in GROUPS:
        sensors = GROUPS[sensor_txt]
    else:
        names = {k.lower(): k for k in READING_KEYS}
        if sensor_txt.lower() not in names:
            allowed = ", ".join((*READING_KEYS, *GROUPS))
            raise FaultSpecError(spec, f"unknown sensor {sensor_txt!r} (one of {allowed})")
        sensors = (names[sensor_txt.lower()],)
    window = None
    if "@" in rest:
        rest, window = rest.split("@", 1)
    value_txt: str | None = None
    if "=" in rest:
        kind_txt, value_txt = rest.split("=", 1)
    else:
        kind_txt = rest
    kind = kind_txt.strip().lower()
    kind = _ALIASES.get(kind, kind)
    if kind not in KINDS:
        raise FaultSpecError(
            spec, f"unknown fault kind {kind_txt.strip()!r} (one of {', '.join(KINDS)})"
        )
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
