"""Verdicts and results: what every check returns.

Every check ends in exactly one verdict:

``proved``
    z3 found the negation unsatisfiable (or a structural fact holds exactly).
``violated``
    a witness was found **and replayed in plain floating point** and confirmed.
``unknown``
    the solver timed out, gave up, or only an abstraction was violated and the
    concrete replay did not confirm it; ``message`` says why.

Some checks are informational (e.g. the implicit "stay" of a state where no
guard holds): they carry ``severity="info"`` and a ``proved``/``violated``
verdict still describes the fact found, but do not fail the run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

from baliza.rules.errors import Loc


class Verdict(StrEnum):
    PROVED = "proved"
    VIOLATED = "violated"
    UNKNOWN = "unknown"


@dataclass(frozen=True)
class Location:
    file: str
    line: int
    column: int

    @classmethod
    def of(cls, loc: Loc) -> Location:
        return cls(loc.file, loc.line, loc.col)


@dataclass(frozen=True)
class Related:
    """A table line a result also involves, with what happens there.

    Attributes
    ----------
    location : Location
    message : str
        E.g. ``tick 3: S2.stop fires, POSITION -> PLAN``.
    step : bool
        Part of the witness's flow (a transition it fires, in order): SARIF shows
        these as the ``codeFlows`` thread of the result.
    """

    location: Location
    message: str
    step: bool = False


@dataclass(frozen=True)
class Result:
    """One check's outcome.

    Attributes
    ----------
    id : str
        Stable id, e.g. ``guard.overlap.MEASURE.S1.gap-short~S1.gap-found``.
    kind : str
        Family of check, e.g. ``guard.overlap``, ``invariant.induction``, ``geometry.tangent``.
    verdict : Verdict
    location : Location or None
        The rule-file element the result is about.
    message : str
        Plain words for a reviewer who never saw z3.
    witness : mapping or None
        Concrete values (inputs, registers, a trace as a list of steps, ...).
    severity : {"error", "warning", "info"}
        How a ``violated`` verdict counts: ``error`` fails the run, ``warning`` and
        ``info`` are reported only.
    seconds : float
        Wall time of this result's own solver queries and replays [s]; work shared
        by a group of results (the reachability rounds, the inductive candidate set)
        is counted once, in :attr:`Report.groups`.
    related : tuple of Related
        Other table lines involved: the transitions a witness fires, in order; the
        criterion an acceptance failure misses, with its measured value.
    cause : str or None
        The id of the result this one only follows from (e.g. the dead guards of a
        state proved unreachable follow from ``reach.STATE``); such results have
        severity ``info`` and do not repeat the cause's verdict.
    """

    id: str
    kind: str
    verdict: Verdict
    location: Location | None
    message: str
    witness: Mapping[str, Any] | None = None
    severity: str = "error"
    seconds: float = 0.0
    details: Mapping[str, Any] = field(default_factory=dict)
    related: tuple[Related, ...] = ()
    cause: str | None = None

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["verdict"] = self.verdict.value
        return d


@dataclass(frozen=True)
class Report:
    """All results of one run on one table.

    Attributes
    ----------
    groups : tuple of (str, float)
        Wall time of each phase of the run [s], in order (``structure``,
        ``reachability``, ``invariants``, ``guards``, ...), each counted once.
    strict : bool
        Count results of severity ``warning`` like errors (``--strict``): a
        violated warning makes the run violated, an unknown one inconclusive.
    """

    table: str
    file: str
    results: Sequence[Result]
    seconds: float = 0.0
    strict: bool = False
    groups: tuple[tuple[str, float], ...] = ()

    def counts(self, r: Result) -> bool:
        """Whether ``r`` decides the verdict (severity error, or warning when strict)."""
        return r.severity == "error" or (self.strict and r.severity == "warning")

    @property
    def verdict(self) -> Verdict:
        """``violated`` if a deciding result (:meth:`counts`) is violated, else
        ``unknown`` if one is unknown, else ``proved``. Results of lower severity
        are reported and never change it."""
        if any(r.verdict is Verdict.VIOLATED and self.counts(r) for r in self.results):
            return Verdict.VIOLATED
        if any(r.verdict is Verdict.UNKNOWN and self.counts(r) for r in self.results):
            return Verdict.UNKNOWN
        return Verdict.PROVED

    @property
    def exit_code(self) -> int:
        """0 proved, 1 violated, 3 inconclusive (the README's contract)."""
        return {Verdict.PROVED: 0, Verdict.VIOLATED: 1, Verdict.UNKNOWN: 3}[self.verdict]
