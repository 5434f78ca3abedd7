"""Stage 3: the immutable table model that ``fsm`` and ``verify`` consume.

Everything here is a frozen dataclass; expressions are parsed trees
(:mod:`rules.expr`) that carry their source locations. Names are resolved and
all constants (vehicle, params, derived) are evaluated to floats at load time.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from baliza.rules.errors import Loc
from baliza.rules.expr import Expr

#: Final-pose metrics that acceptance criteria may read, with their units.
METRICS: Mapping[str, str] = MappingProxyType(
    {
        "heading_error": "rad",
        "lateral_offset": "mm",
        "gap_front": "mm",
        "gap_rear": "mm",
        "centring_error": "mm",
    }
)

#: The outputs every table drives.
OUTPUTS: tuple[str, ...] = ("speed", "steer")

#: Vehicle constants, with their units.
VEHICLE_KEYS: Mapping[str, str] = MappingProxyType(
    {"W": "mm", "L": "mm", "l": "mm", "b": "mm", "theta_max": "rad", "v_max": "mm/s"}
)


@dataclass(frozen=True)
class Constant:
    """A vehicle constant, parameter or derived quantity, evaluated at load time."""

    name: str
    kind: str  # "vehicle", "param" or "derived"
    expr: Expr
    value: float
    loc: Loc


@dataclass(frozen=True)
class Input:
    """A sensor reading the controller receives every tick, with its domain."""

    name: str
    lo: float
    hi: float
    unit: str
    max_step: float | None
    loc: Loc
    doc: str = ""


@dataclass(frozen=True)
class Register:
    """Controller memory: initial value and (optional) domain."""

    name: str
    init: float
    lo: float | None
    hi: float | None
    unit: str
    loc: Loc
    doc: str = ""


@dataclass(frozen=True)
class OutputSpec:
    """The declared domain of an output (``speed`` [mm/s] or ``steer`` [rad])."""

    name: str
    lo: float
    hi: float
    unit: str
    loc: Loc


@dataclass(frozen=True)
class State:
    """A control state and the outputs it commands while active."""

    name: str
    initial: bool
    final: bool
    complete: bool
    outputs: Mapping[str, Expr]
    step: str
    doc: str
    loc: Loc
    output_locs: Mapping[str, Loc] = field(default_factory=dict)


@dataclass(frozen=True)
class Assignment:
    """``register := expr``; assignments of a transition run in order."""

    register: str
    expr: Expr
    loc: Loc


@dataclass(frozen=True)
class Transition:
    """A guarded transition; ``index`` is its position in the file (priority)."""

    id: str
    source: str
    target: str
    guard: Expr
    assignments: tuple[Assignment, ...]
    step: str
    doc: str
    loc: Loc
    index: int
    guard_loc: Loc


@dataclass(frozen=True)
class Invariant:
    """``always`` property, optionally restricted to some states."""

    id: str
    expr: Expr
    states: tuple[str, ...] | None
    doc: str
    loc: Loc


@dataclass(frozen=True)
class Criterion:
    """An acceptance criterion of a finished maneuver, over :data:`METRICS`."""

    id: str
    expr: Expr
    doc: str
    loc: Loc


@dataclass(frozen=True)
class Maneuver:
    """Roles of the S-shaped maneuver (for the geometry obligations of Eq. 1 and Eq. 5).

    Attributes
    ----------
    start : str
        Id of the transition that lets the maneuver start (vehicle at I of Eq. 5).
    arcs : tuple of str
        States driving the first and the second arc.
    gap, lateral : str
        Registers holding p and d [mm].
    length : str
        Register holding the planned length of the S along the kerb [mm]: the S of
        Eq. 5 ends at F = (-length, -(W + d)). The gap register unless declared.
    """

    start: str
    arcs: tuple[str, str]
    gap: str
    lateral: str
    loc: Loc
    length: str = ""

    @property
    def planned(self) -> str:
        """The register of the planned S length (``length``, else ``gap``)."""
        return self.length or self.gap


@dataclass(frozen=True)
class Table:
    """A loaded, validated rule table.

    Attributes
    ----------
    constants : mapping of str to float
        Values of vehicle constants, params and derived quantities (and ``pi``,
        ``deg``) [mm, rad, mm/s].
    """

    id: str
    source: str
    file: str
    doc: str
    constants_decl: tuple[Constant, ...]
    inputs: tuple[Input, ...]
    registers: tuple[Register, ...]
    outputs: tuple[OutputSpec, ...]
    states: tuple[State, ...]
    transitions: tuple[Transition, ...]
    invariants: tuple[Invariant, ...]
    acceptance: tuple[Criterion, ...]
    loc: Loc
    maneuver: Maneuver | None = None

    @property
    def constants(self) -> Mapping[str, float]:
        from baliza.rules.expr import CONSTANTS

        values = dict(CONSTANTS)
        values.update({c.name: c.value for c in self.constants_decl})
        return MappingProxyType(values)

    @property
    def initial(self) -> State:
        """The initial state."""
        return next(s for s in self.states if s.initial)

    def state(self, name: str) -> State:
        """The state called ``name``; ``KeyError`` if there is none."""
        for s in self.states:
            if s.name == name:
                return s
        raise KeyError(name)

    def outgoing(self, name: str) -> tuple[Transition, ...]:
        """Transitions leaving state ``name``, in priority (file) order."""
        return tuple(t for t in self.transitions if t.source == name)

    def transition(self, tid: str) -> Transition:
        for t in self.transitions:
            if t.id == tid:
                return t
        raise KeyError(tid)

    def input(self, name: str) -> Input:
        for i in self.inputs:
            if i.name == name:
                return i
        raise KeyError(name)

    def register(self, name: str) -> Register:
        for r in self.registers:
            if r.name == name:
                return r
        raise KeyError(name)

    def output(self, name: str) -> OutputSpec:
        for o in self.outputs:
            if o.name == name:
                return o
        raise KeyError(name)

    @property
    def initial_registers(self) -> dict[str, float]:
        return {r.name: r.init for r in self.registers}
