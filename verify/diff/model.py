"""The result objects of ``baliza diff``: what changed, where, and how sure we are.

A :class:`DiffReport` holds

* :class:`Change` rows: declarations (vehicle, params, derived constants, inputs,
  registers, outputs) and the structure (states and transitions added, removed,
  renamed, moved; guards, assignments, targets and outputs edited as text);
* :class:`StateResult` rows: per state present in both tables and per kind of
  behaviour, whether z3 proved that the two tables behave alike there, found a
  difference, or could not decide;
* :class:`Difference` rows: each behaviour difference with its witness (inputs,
  registers, what each table does), replayed in floats by both reference
  engines, and whether it is reachable;
* :class:`VerdictChange` rows: results of ``baliza check`` whose verdict changed;
* a :class:`ClosedLoopDiff` (``--closed-loop``).

Kinds of behaviour (:data:`KINDS`): ``fires`` (different transitions fire),
``target`` (the machines go to different states), ``register`` (a register both
tables declare gets different values), ``output`` (different ``speed`` [mm/s] or
``steer`` [rad]), ``error`` (one table fails evaluating, the other does not).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from baliza.verify.results import Location, Verdict

#: Kinds of behaviour compared in every state.
KINDS: tuple[str, ...] = ("fires", "target", "register", "output", "error")

#: Reachability of a local difference.
REACHABLE = "reachable"
UNREACHABLE = "unreachable"
UNDECIDED = "undecided"


@dataclass(frozen=True)
class Change:
    """A change of a declaration or of the structure (no solver involved).

    Attributes
    ----------
    section : str
        ``vehicle``, ``params``, ``derived``, ``inputs``, ``registers``, ``outputs``,
        ``states``, ``transitions``, ``invariants``, ``acceptance`` or ``maneuver``.
    name : str
        The element (``R_min``, ``SR1``, ``S3.go``, ``ARC1.steer``).
    what : str
        ``changed``, ``added``, ``removed``, ``renamed``, ``moved`` or ``edited``
        (an expression's text; whether it behaves differently is for z3 to say).
    old, new : str or None
        The element in each table, in words with values and units.
    old_loc, new_loc : Location or None
    """

    section: str
    name: str
    what: str
    old: str | None
    new: str | None
    old_loc: Location | None
    new_loc: Location | None

    @property
    def message(self) -> str:
        if self.what == "added":
            return f"{self.section} {self.name} added: {self.new}"
        if self.what == "removed":
            return f"{self.section} {self.name} removed (was {self.old})"
        return f"{self.section} {self.name} {self.what}: {self.old} -> {self.new}"


@dataclass(frozen=True)
class StateResult:
    """Whether the tables behave alike in one state for one kind of behaviour.

    ``verdict`` is ``proved`` (no difference for any input and register values in
    the declared domains), ``violated`` (a replayed difference) or ``unknown``
    (``message`` says why). ``item`` names the register or output (else ``""``).
    ``reach_proved`` is set when the same question is unsat over the proved
    invariants of both tables (no *reachable* difference)."""

    state: str
    new_state: str
    kind: str
    item: str
    verdict: Verdict
    message: str
    reach_proved: bool = False
    seconds: float = 0.0

    @property
    def key(self) -> str:
        return f"{self.state}.{self.kind}" + (f".{self.item}" if self.item else "")


@dataclass(frozen=True)
class Difference:
    """A behaviour difference in one state, with its witness.

    Attributes
    ----------
    id : str
        ``STATE.KIND[.ITEM].OLD~NEW`` (the transitions each table fires, ``-`` none).
    verdict : Verdict
        ``violated``: both reference engines, started in the witness state with the
        witness registers and fed the witness inputs, really differ; ``unknown``:
        z3 found the point (real arithmetic, abstracted trigonometry) but the float
        replay did not confirm it.
    witness : mapping
        ``state``, ``registers`` (by table: ``old``, ``new``), ``inputs`` (None: no
        reading), and what each table does (``old``, ``new``: ``transition``,
        ``state``, ``registers``, ``outputs``, ``error``).
    reach : str
        :data:`REACHABLE` (``trace`` replays it from the initial state in both
        tables), :data:`UNREACHABLE` (proved: the proved invariants of both tables
        exclude it) or :data:`UNDECIDED` (``reach_message`` says how far it was searched).
    """

    id: str
    state: str
    new_state: str
    kind: str
    item: str
    verdict: Verdict
    message: str
    witness: Mapping[str, Any] | None
    old_loc: Location | None
    new_loc: Location | None
    old_transition: str | None = None
    new_transition: str | None = None
    reach: str = UNDECIDED
    reach_message: str = ""
    trace: Sequence[Mapping[str, Any]] | None = None


@dataclass(frozen=True)
class VerdictChange:
    """A result of ``baliza check`` whose verdict differs (``None``: no such result)."""

    id: str
    kind: str
    severity: str
    old: str | None
    new: str | None
    old_loc: Location | None
    new_loc: Location | None
    message: str


@dataclass(frozen=True)
class CellChange:
    """One kind of closed-loop change (``parked-ok -> refused``) over the grid.

    ``cells`` are the (d, p) [mm] cells, ``representative`` the one closest to their
    centre, with the ``baliza sim`` commands that replay it for each table."""

    old: str
    new: str
    cells: tuple[tuple[float, float], ...]
    representative: tuple[float, float]
    old_command: str
    new_command: str


@dataclass(frozen=True)
class ClosedLoopDiff:
    """Both tables swept over the same (d, p) grid by the batch kernel."""

    d_values: tuple[float, ...]
    p_values: tuple[float, ...]
    old_classes: tuple[tuple[str, ...], ...]
    new_classes: tuple[tuple[str, ...], ...]
    changes: tuple[CellChange, ...]
    old_counts: Mapping[str, int]
    new_counts: Mapping[str, int]
    seconds: float
    plot: str | None = None

    @property
    def cells(self) -> int:
        return len(self.d_values) * len(self.p_values)

    @property
    def changed(self) -> int:
        return sum(len(c.cells) for c in self.changes)


@dataclass(frozen=True)
class Equivalence:
    """The answer to "do the two machines behave alike on every reachable tick?".

    ``verdict``: ``proved`` (by induction: the same initial configuration and no
    local difference over the proved invariants of both tables), ``violated`` (a
    divergence replayed from the initial state) or ``unknown``."""

    verdict: Verdict
    message: str
    depth: int


@dataclass(frozen=True)
class SideInfo:
    """How a side was named and what it is."""

    spec: str
    file: str
    table: str
    revision: str | None


@dataclass(frozen=True)
class DiffReport:
    """Everything ``baliza diff`` found (see the module docstring).

    ``strict``: declaration, structure and verdict changes count as differences
    for :attr:`exit_code` too.
    """

    old: SideInfo
    new: SideInfo
    changes: Sequence[Change]
    states: Sequence[StateResult]
    differences: Sequence[Difference]
    equivalence: Equivalence
    verdicts: Sequence[VerdictChange] | None = None
    closed_loop: ClosedLoopDiff | None = None
    seconds: float = 0.0
    strict: bool = False
    notes: Sequence[str] = field(default_factory=tuple)

    @property
    def verdict(self) -> str:
        """``equal`` (no behavioural difference, proved), ``different`` (one found and
        replayed) or ``undecided``."""
        if self.equivalence.verdict is Verdict.VIOLATED:
            return "different"
        if self.closed_loop is not None and self.closed_loop.changed:
            return "different"
        if self.strict and (self.changes or self.verdicts):
            return "different"
        if self.equivalence.verdict is Verdict.PROVED:
            return "equal"
        return "undecided"

    @property
    def exit_code(self) -> int:
        """0 equal, 1 different, 3 undecided (the README's contract)."""
        return {"equal": 0, "different": 1, "undecided": 3}[self.verdict]
