"""The reference engine: a rule table run by a ``transitions`` state machine.

Semantics (one synchronous step per controller tick):

1. The inputs of the tick are read. A reading that is NaN (no laser return) or
   outside its declared range counts as *no reading*.
2. The transitions leaving the current state are tried **in file order**
   (priority); the first whose guard is true fires. A transition whose guard
   or assignments read an input without a reading is not enabled. At most one
   transition fires per tick; if none fires the machine stays (implicit stay).
3. The register assignments of the fired transition run in the order written,
   each seeing the values assigned before it.
4. The outputs (``speed`` [mm/s], ``steer`` [rad]) are the expressions of the
   state the machine is in after the step, evaluated with the new registers.

The machine is built with ``auto_transitions=False`` and is handed only
callables (never strings, which ``transitions`` would resolve as dotted import
paths). Every expression was parsed and resolved when the table was loaded.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from transitions import Machine

from baliza.rules.evaluate import EvalError, compile_scalar
from baliza.rules.model import OUTPUTS, Table, Transition


class ControllerError(RuntimeError):
    """A table could not be evaluated on a tick (e.g. a division by zero).

    Attributes
    ----------
    state : str
        State in which it happened.
    element : str
        What was being evaluated (``transition S2.stop guard``, ``state ARC1 steer``).
    """

    def __init__(self, message: str, state: str, element: str) -> None:
        super().__init__(f"{element} in state {state}: {message}")
        self.state = state
        self.element = element


@dataclass(frozen=True)
class StepResult:
    """What one tick did."""

    tick: int
    t: float
    source: str
    state: str
    transition: str | None
    speed: float
    steer: float
    registers: Mapping[str, float]
    inputs: Mapping[str, float]


@dataclass(frozen=True)
class _Compiled:
    transition: Transition
    guard: Callable[[Mapping[str, Any]], Any]
    assigns: tuple[tuple[str, Callable[[Mapping[str, Any]], Any]], ...]
    reads_inputs: frozenset[str]


class _MachineModel:
    """The object ``transitions`` decorates with ``state`` and the ``tick()`` trigger."""

    state: str


@dataclass
class TableController:
    """Run a :class:`~rules.model.Table` tick by tick.

    Implements the simulator's :class:`sim.protocol.Controller` protocol.

    Examples
    --------
    >>> from baliza.rules import load
    >>> c = TableController(load("paper"))
    >>> r = c.step({"SF1": 100.0, "SF2": 200.0, "SF3": 4000.0, "SR1": 100.0,
    ...             "SR2": 200.0, "SR3": 900.0, "heading": 0.0, "odometer": 0.0})
    >>> r.state, r.speed, r.steer
    ('SEARCH', 100.0, 0.0)
    """

    table: Table
    record: bool = True
    trace: list[StepResult] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        t = self.table
        self._fired: str | None = None
        self._constants = dict(t.constants)
        self._input_names = tuple(i.name for i in t.inputs)
        self._domains = {i.name: (i.lo, i.hi) for i in t.inputs}
        self._outputs = {
            s.name: tuple((o, compile_scalar(s.outputs[o]), frozenset(s.outputs[o].names()))
                          for o in OUTPUTS)
            for s in t.states
        }
        self._finals = frozenset(s.name for s in t.states if s.final)
        self._model = _MachineModel()
        self._machine = Machine(
            model=self._model,
            states=[s.name for s in t.states],
            initial=t.initial.name,
            auto_transitions=False,
            send_event=False,
            ignore_invalid_triggers=True,
        )
        input_set = set(self._input_names)
        for tr in t.transitions:
            reads = tr.guard.names() | {n for a in tr.assignments for n in a.expr.names()}
            compiled = _Compiled(
                tr,
                compile_scalar(tr.guard),
                tuple((a.register, compile_scalar(a.expr)) for a in tr.assignments),
                frozenset(reads & input_set),
            )
            self._machine.add_transition(
                "tick",
                tr.source,
                tr.target,
                conditions=[self._condition(compiled)],
                before=[self._action(compiled)],
            )
        self._trigger: Callable[[], bool] = getattr(self._model, "tick", lambda: False)
        self.reset()

    # -- callbacks handed to transitions (callables only) -------------------------

    def _condition(self, c: _Compiled) -> Callable[[], bool]:
        def condition() -> bool:
            if not c.reads_inputs.isdisjoint(self._missing):
                return False
            try:
                return bool(c.guard(self._env))
            except EvalError as exc:
                raise ControllerError(str(exc), c.transition.source,
                                      f"transition {c.transition.id} guard") from None

        return condition

    def _action(self, c: _Compiled) -> Callable[[], None]:
        def action() -> None:
            # all or nothing: a failing assignment leaves every register unchanged
            env = dict(self._env)
            new: dict[str, float] = {}
            for reg, fn in c.assigns:
                try:
                    value = float(fn(env))
                except EvalError as exc:
                    raise ControllerError(str(exc), c.transition.source,
                                          f"transition {c.transition.id} set {reg}") from None
                if not math.isfinite(value):
                    raise ControllerError(f"{reg} would become {value}", c.transition.source,
                                          f"transition {c.transition.id} set {reg}")
                env[reg] = value
                new[reg] = value
            self._env.update(new)
            self._registers.update(new)
            self._fired = c.transition.id

        return action

    # -- the controller protocol -------------------------------------------------

    @property
    def state(self) -> str:
        return self._model.state

    @property
    def finished(self) -> bool:
        return self._model.state in self._finals

    @property
    def last_transition(self) -> str | None:
        return self._last

    @property
    def registers(self) -> dict[str, float]:
        return dict(self._registers)

    def reset(self) -> None:
        self._machine.set_state(self.table.initial.name, model=self._model)
        self._registers = dict(self.table.initial_registers)
        self._missing: set[str] = set()
        self._env: dict[str, Any] = {}
        self._last: str | None = None
        self._fired = None
        self._tick = 0
        self.trace = []

    def restore(self, state: str, registers: Mapping[str, float]) -> None:
        """Put the machine in ``state`` with ``registers`` (a configuration in the middle
        of a run, e.g. the start of a witness of a single tick); registers not named
        keep their initial values [mm, rad]."""
        if state not in {s.name for s in self.table.states}:
            raise ValueError(f"no state '{state}' in table {self.table.id}")
        unknown = set(registers) - set(self._registers)
        if unknown:
            raise ValueError(f"no register {', '.join(sorted(unknown))} in table {self.table.id}")
        self.reset()
        self._machine.set_state(state, model=self._model)
        self._registers.update({k: float(v) for k, v in registers.items()})

    def step(self, readings: Mapping[str, float], t: float = 0.0) -> StepResult:
        """One tick: choose and fire at most one transition, then compute the outputs.

        Parameters
        ----------
        readings : mapping
            A value for every declared input ([mm], [rad]); NaN means no reading.
        t : float
            Simulated time [s], for the trace only.
        """
        inputs: dict[str, float] = {}
        missing: set[str] = set()
        for name in self._input_names:
            if name not in readings:
                raise ValueError(f"missing input '{name}' (table {self.table.id})")
            v = float(readings[name])
            lo, hi = self._domains[name]
            if not (lo <= v <= hi):  # NaN fails too
                missing.add(name)
            inputs[name] = v
        self._missing = missing
        env = self._env = {**self._constants, **self._registers, **inputs}
        source = self._model.state
        self._fired = None
        self._trigger()
        state = self._model.state
        out: dict[str, float] = {}
        for name, fn, reads in self._outputs[state]:
            if missing and not reads.isdisjoint(missing):
                raise ControllerError(f"{name} reads an input without a reading", state,
                                      f"state {state} {name}")
            try:
                out[name] = float(fn(env))
            except EvalError as exc:
                raise ControllerError(str(exc), state, f"state {state} {name}") from None
            if not math.isfinite(out[name]):
                raise ControllerError(f"{name} would be {out[name]}", state,
                                      f"state {state} {name}")
        self._last = self._fired
        result = StepResult(self._tick, t, source, state, self._fired, out["speed"],
                            out["steer"], dict(self._registers), inputs)
        self._tick += 1
        if self.record:
            self.trace.append(result)
        return result
