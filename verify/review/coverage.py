"""Coverage of a table by the simulations of a review: transitions and comparisons.

A :class:`GuardProbe` watches ticks of either engine -- the reference engine's
steps (:meth:`GuardProbe.observe_steps`, from a ``TableController`` built with
``record=True``) and the batch kernel's lanes (:class:`ProbingKernelController`,
a :class:`fsm.batch.KernelController` that looks at every tick before it runs it)
-- and counts, per *source* of evidence (``"search"``, ``"sweep"``):

* how often each transition fired;
* for every comparison (``a < b``, ``a >= b``, ...) inside each guard, how often it
  was true and how often false on the ticks where that guard was *tried*: the
  machine was in the transition's source state, no transition of higher
  priority fired, and every input the transition reads had a reading. Each
  comparison is evaluated on its own there (condition coverage, not the
  short-circuit order of ``and``/``or``); a comparison whose operands are not
  finite numbers on a tick (a partial operation) counts neither way.

The guards are the parsed expressions of the loaded table, compiled by
:func:`rules.evaluate.compile_numpy`: nothing is written twice. What the
simulations did not exercise is matched with the verifier's results by
:func:`classify` (z3 proved it unreachable or dead, or neither).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.fsm.batch import KernelController
from baliza.fsm.batch_state import RUNNING, StepOutput
from baliza.fsm.engine import StepResult
from baliza.rules.evaluate import compile_numpy
from baliza.rules.expr import Compare
from baliza.rules.model import Table, Transition
from baliza.verify.results import Result, Verdict

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the sources of evidence a review counts, in display order
SOURCES: tuple[str, ...] = ("search", "sweep")

_OPS: Mapping[str, Callable[[Any, Any], Any]] = {
    "<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal,
    "==": np.equal, "!=": np.not_equal,
}


@dataclass
class ComparisonCoverage:
    """One comparison of one guard and the outcomes seen, per source.

    Attributes
    ----------
    transition : str
        Id of the transition whose guard holds it.
    text : str
        The comparison as written (unparsed from the loaded tree).
    line, column : int
        Where it starts in the rule file.
    true, false : dict of str to int
        Ticks on which it was true / false, per source.
    """

    transition: str
    text: str
    line: int
    column: int
    true: dict[str, int] = field(default_factory=dict)
    false: dict[str, int] = field(default_factory=dict)

    def seen(self, outcome: bool) -> bool:
        """Whether any source saw the comparison take ``outcome``."""
        counts = self.true if outcome else self.false
        return any(v > 0 for v in counts.values())


@dataclass
class TransitionCoverage:
    """One transition: firings and tries per source, and its comparisons."""

    id: str
    source: str
    target: str
    line: int
    guard: str = ""
    fired: dict[str, int] = field(default_factory=dict)
    tried: dict[str, int] = field(default_factory=dict)
    comparisons: list[ComparisonCoverage] = field(default_factory=list)

    @property
    def exercised(self) -> bool:
        """Whether a simulation fired it."""
        return any(v > 0 for v in self.fired.values())


@dataclass
class Coverage:
    """Everything the probe counted, plus what each source ran.

    Attributes
    ----------
    transitions : list of TransitionCoverage
        In file order.
    runs : dict of str to int
        Closed-loop runs observed per source.
    ticks : dict of str to int
        Controller ticks observed per source.
    """

    transitions: list[TransitionCoverage]
    runs: dict[str, int] = field(default_factory=dict)
    ticks: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class _Probe:
    transition: Transition
    guard: Callable[[Mapping[str, Any]], Any]
    reads: tuple[str, ...]
    comparisons: tuple[tuple[Callable[[Mapping[str, Any]], Any],
                             Callable[[Mapping[str, Any]], Any], Callable[[Any, Any], Any]], ...]


class GuardProbe:
    """Counts transitions fired and comparison outcomes seen (see the module docstring).

    Parameters
    ----------
    table : Table

    Examples
    --------
    >>> from baliza.rules import load
    >>> probe = GuardProbe(load("paper"))
    >>> [c.text for c in probe.coverage.transitions[1].comparisons]
    ['SF1 <= d_min + W', 'odometer - x_gap < p_min']
    """

    def __init__(self, table: Table) -> None:
        self.table = table
        self.constants = dict(table.constants)
        self.state_index = {s.name: i for i, s in enumerate(table.states)}
        self.domains = {i.name: (i.lo, i.hi) for i in table.inputs}
        inputs = set(self.domains)
        self._by_state: dict[int, list[tuple[int, _Probe]]] = {}
        cov: list[TransitionCoverage] = []
        for k, tr in enumerate(table.transitions):
            reads = tr.guard.names() | {n for a in tr.assignments for n in a.expr.names()}
            cmps = [n for n in tr.guard.walk() if isinstance(n, Compare)]
            probe = _Probe(tr, compile_numpy(tr.guard), tuple(sorted(reads & inputs)),
                           tuple((compile_numpy(c.left), compile_numpy(c.right), _OPS[c.op])
                                 for c in cmps))
            self._by_state.setdefault(self.state_index[tr.source], []).append((k, probe))
            cov.append(TransitionCoverage(
                tr.id, tr.source, tr.target, tr.loc.line, str(tr.guard),
                comparisons=[ComparisonCoverage(tr.id, str(c), c.loc.line, c.loc.col)
                             for c in cmps]))
        self.coverage = Coverage(cov)
        self._tid = {t.id: k for k, t in enumerate(table.transitions)}

    # ------------------------------------------------------------------ counting
    def observe(self, source: str, states: NDArray[np.int64], env: Mapping[str, Any],
                fired: Sequence[str | None] | None = None) -> None:
        """Count one batch of ticks: lane ``i`` was in state ``states[i]`` (index into
        ``table.states``) with the values ``env`` (constants, registers before the
        tick, inputs; arrays of one value per lane). ``fired``: the transition each
        lane's engine fired (``None``: none), counted as firings."""
        n = int(states.shape[0])
        if n == 0:
            return
        cov = self.coverage
        cov.ticks[source] = cov.ticks.get(source, 0) + n
        missing = {}
        for name, (lo, hi) in self.domains.items():
            if name in env:
                v = np.asarray(env[name], dtype=float)
                missing[name] = ~((v >= lo) & (v <= hi))
        with np.errstate(all="ignore"):
            for st, probes in self._by_state.items():
                left = states == st
                if not left.any():
                    continue
                for k, p in probes:
                    tried = left.copy()
                    for name in p.reads:
                        tried &= ~missing.get(name, np.ones(n, dtype=bool))
                    tc = cov.transitions[k]
                    count = int(tried.sum())
                    if count == 0:
                        continue
                    tc.tried[source] = tc.tried.get(source, 0) + count
                    for (lf, rf, op), cc in zip(p.comparisons, tc.comparisons, strict=True):
                        a = np.broadcast_to(np.asarray(lf(env), dtype=float), (n,))
                        b = np.broadcast_to(np.asarray(rf(env), dtype=float), (n,))
                        ok = tried & np.isfinite(a) & np.isfinite(b)
                        res = np.asarray(op(a, b), dtype=bool)
                        t = int((ok & res).sum())
                        f = int((ok & ~res).sum())
                        cc.true[source] = cc.true.get(source, 0) + t
                        cc.false[source] = cc.false.get(source, 0) + f
                    g = np.broadcast_to(np.asarray(p.guard(env), dtype=bool), (n,))
                    left &= ~(tried & g)
        if fired is not None:
            for tid in fired:
                if tid is not None and tid in self._tid:
                    tc = cov.transitions[self._tid[tid]]
                    tc.fired[source] = tc.fired.get(source, 0) + 1

    def observe_steps(self, source: str, steps: Sequence[StepResult]) -> None:
        """Count the ticks of one reference-engine run (``TableController.trace``)."""
        cov = self.coverage
        cov.runs[source] = cov.runs.get(source, 0) + 1
        if not steps:
            return
        regs0 = self.table.initial_registers
        env: dict[str, Any] = dict(self.constants)
        for name in regs0:
            before = [regs0[name]] + [s.registers[name] for s in steps[:-1]]
            env[name] = np.asarray(before, dtype=float)
        for name in self.domains:
            env[name] = np.asarray([s.inputs[name] for s in steps], dtype=float)
        states = np.asarray([self.state_index[s.source] for s in steps], dtype=np.int64)
        self.observe(source, states, env, [s.transition for s in steps])

    def kernel_controller(self, source: str = "sweep") -> Callable[[Table], KernelController]:
        """A factory for :func:`verify.sweep.batch.simulate_batch` whose controllers
        report every tick to this probe under ``source``."""
        probe = self

        def make(table: Table) -> KernelController:
            return ProbingKernelController(table, probe, source)

        return make


class ProbingKernelController(KernelController):
    """A batch controller that shows every tick to a :class:`GuardProbe` first."""

    def __init__(self, table: Table, probe: GuardProbe, source: str) -> None:
        super().__init__(table)
        self.probe, self.source = probe, source
        names = self.kernel.state_names
        self._to_table = np.asarray([probe.state_index[n] for n in names], dtype=np.int64)

    def reset(self, n: int) -> None:
        super().reset(n)
        cov = self.probe.coverage
        cov.runs[self.source] = cov.runs.get(self.source, 0) + n

    def step(self, readings: Mapping[str, Any], t: float = 0.0) -> StepOutput:
        bs = self.batch
        live = np.flatnonzero(bs.status == RUNNING)
        env: dict[str, Any] = dict(self.probe.constants)
        for name, v in bs.registers.items():
            env[name] = np.asarray(v, dtype=float)[live]
        for name in self.kernel.input_names:
            if name in readings:
                v = np.broadcast_to(np.asarray(readings[name], dtype=float), (bs.n,))
                env[name] = v[live]
        states = self._to_table[bs.state[live]]
        out = super().step(readings, t)
        ids = self.kernel.transition_ids
        fired = [ids[int(c)] if c >= 0 else None for c in out.fired[live]]
        self.probe.observe(self.source, states, env, fired)
        return out


# ---------------------------------------------------------------------- verdicts
@dataclass(frozen=True)
class Status:
    """What is known of one transition that no simulation fired, or one comparison
    outcome no simulation saw.

    Attributes
    ----------
    kind : {"exercised", "z3", "neither"}
    text : str
        Plain words.
    result : str or None
        Id of the verifier result that settles it.
    """

    kind: str
    text: str
    result: str | None = None


def _by_id(results: Sequence[Result]) -> dict[str, Result]:
    return {r.id: r for r in results}


def transition_status(tc: TransitionCoverage, results: Sequence[Result]) -> Status:
    """Exercised by a simulation, or proved unreachable/dead by z3, or neither."""
    if tc.exercised:
        where = ", ".join(f"{s} x{n}" for s, n in tc.fired.items() if n)
        return Status("exercised", f"fired ({where})")
    by = _by_id(results)
    for rid, what in ((f"guard.dead.{tc.id}", "dead: its guard never holds when tried"),
                      (f"reach.{tc.source}", f"its state {tc.source} is unreachable"),
                      (f"structure.unreachable.{tc.source}",
                       f"its state {tc.source} has no path from the initial state")):
        r = by.get(rid)
        if r is not None and r.verdict is Verdict.VIOLATED:
            return Status("z3", f"z3: {what}", rid)
    fires = by.get(f"guard.fires.{tc.id}")
    if fires is not None and fires.verdict is Verdict.PROVED:
        return Status("neither", "not exercised; z3 found a trace on which it fires "
                      "(not dead), no simulation went there", fires.id)
    return Status("neither", "not exercised, and no result proves it unreachable or dead")


def comparison_status(tc: TransitionCoverage, cc: ComparisonCoverage, outcome: bool,
                      results: Sequence[Result]) -> Status:
    """The same for one outcome (``True``/``False``) of one comparison."""
    if cc.seen(outcome):
        counts = cc.true if outcome else cc.false
        where = ", ".join(f"{s} x{n}" for s, n in counts.items() if n)
        return Status("exercised", f"seen ({where})")
    ts = transition_status(tc, results)
    if ts.kind == "z3" and ts.result is not None and not ts.result.startswith("guard.dead"):
        return Status("z3", f"{ts.text}: the guard is never tried", ts.result)
    whole = len(tc.comparisons) == 1 and tc.guard == cc.text
    if ts.kind == "z3" and outcome and whole:
        return Status("z3", "z3: the guard, this comparison alone, can never hold",
                      ts.result)
    return Status("neither", "not seen by any simulation; no result settles it")


def classify(cov: Coverage, results: Sequence[Result]) -> dict[str, int]:
    """Counts for the summary: transitions and comparison outcomes by status kind."""
    out = {"transitions": len(cov.transitions), "transitions_exercised": 0,
           "transitions_z3": 0, "transitions_neither": 0, "outcomes": 0,
           "outcomes_exercised": 0, "outcomes_z3": 0, "outcomes_neither": 0}
    for tc in cov.transitions:
        out[f"transitions_{transition_status(tc, results).kind}"] += 1
        for cc in tc.comparisons:
            for outcome in (True, False):
                out["outcomes"] += 1
                out[f"outcomes_{comparison_status(tc, cc, outcome, results).kind}"] += 1
    return out
