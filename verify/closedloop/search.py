"""Counterexample search: attack a rule table in the closed loop.

Three methods explore the same :class:`~verify.search_space.SearchSpace` for a
run that violates one of the table's properties
(:mod:`verify.search_props`), counting simulations:

``hypothesis`` (default)
    Hypothesis strategies over the space, ``target()`` on the clearance and the
    robustness of the selected properties, then Hypothesis' shrinking to a
    minimal counterexample (simple values: offsets 0, no noise, no faults, the
    low end of ``d`` and ``p``). Shrinking keeps the property first violated.
``random``
    Uniform sampling of the space with a seeded ``numpy.random.Generator``
    (baseline; no shrinking).
``guided``
    ``scipy.optimize.differential_evolution`` minimising the robustness over
    the unit cube of the space, restarted with new seeds until the budget is
    spent (no shrinking).

Every method is deterministic for a given ``seed``; the Hypothesis example
database is off unless a directory is given (``db``), so two runs with the same
arguments run the same simulations. The budget is a number of simulations of
the search phase (``budget``) and/or wall seconds (``time_s``, covering
shrinking too); shrinking has its own budget in simulations
(``shrink_budget``). The time limit holds inside a simulation as well: every
simulation gets the search's wall-clock deadline (:func:`sim.loop.run`), and one
still running when it passes ends ``stopped`` -- it is neither judged (so never a
counterexample nor a ``no-timeout`` violation) nor counted, and the search ends
"stopped by time" (:attr:`SearchResult.interrupted`). Only the recorded re-run of
a counterexample already found may pass the limit, by at most twice the time its
simulation took plus a second (:data:`REPLAY_GRACE_S`); a re-run cut off there
leaves the counterexample without its trace. Simulations are cached by their
replay command, so a scenario shrinking revisits is not simulated (nor counted)
twice.

The result (:class:`SearchResult`) carries the counterexample as the exact
``baliza sim`` command that replays it; :func:`replay` re-runs it and
:func:`counterexample_report` describes it (rules fired with times, the state
at impact, the colliding shapes, clearances); both live in :mod:`.report`, with
:func:`format_result`, and are re-exported here.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baliza.fsm.engine import TableController
from baliza.rules.model import Table
from baliza.sim import Outcome
from baliza.verify.closedloop.properties import PROPERTIES, Judgement, PropertyJudge, Violation
from baliza.verify.closedloop.report import (
    counterexample_report,
    fired_rules,
    format_result,
    plot_counterexample,
    replay,
)
from baliza.verify.closedloop.space import SearchSpace
from baliza.verify.closedloop.world import Scenario, simulate

METHODS: tuple[str, ...] = ("hypothesis", "random", "guided")

#: Seconds past the time limit (on top of twice the simulation's own time) allowed
#: for the recorded re-run of a counterexample found before the limit.
REPLAY_GRACE_S = 1.0


class _Stop(BaseException):
    """The budget is spent (a BaseException, so Hypothesis does not treat it as a failure)."""


class _Found(Exception):
    """A counterexample (raised inside the Hypothesis test function)."""


@dataclass(frozen=True)
class Evaluation:
    """One simulated point."""

    values: Mapping[str, Any]
    scenario: Scenario
    outcome: Outcome
    judgement: Judgement
    index: int  # 1-based simulation count when it ran
    seconds: float = 0.0  # wall time of the simulation


@dataclass(frozen=True)
class Counterexample:
    """A run violating a property, with everything needed to replay it.

    Attributes
    ----------
    property : str
        The violated property (:data:`verify.search_props.PROPERTIES`).
    message : str
        What went wrong.
    values : mapping
        The point of the search space.
    scenario : Scenario
    outcome : Outcome
        The outcome the search observed (recorded trace).
    replay : str
        The exact ``baliza sim`` command.
    found_at : int
        Simulations run when the first counterexample (before shrinking) was seen.
    shrunk : bool
        Whether it was shrunk.
    """

    property: str
    message: str
    values: Mapping[str, Any]
    scenario: Scenario
    outcome: Outcome
    replay: str
    found_at: int
    shrunk: bool

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict: values, replay command, outcome, report."""
        return {
            "property": self.property,
            "message": self.message,
            "values": {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in self.values.items()},
            "scenario": scenario_json(self.scenario),
            "replay": self.replay,
            "found_at": self.found_at,
            "shrunk": self.shrunk,
            "outcome": self.outcome.to_json(),
        }


@dataclass(frozen=True)
class SearchResult:
    """What a search did and found.

    Attributes
    ----------
    method : str
    properties : tuple of str
        The properties attacked.
    space : SearchSpace
    examples : int
        Simulations run (search and shrinking).
    search_examples, shrink_examples : int
        Simulations of the search phase and of shrinking.
    seconds : float
        Wall time.
    seed : int
    budget, time_s : int or None, float or None
        The limits given.
    counterexample : Counterexample or None
    stopped_by : str
        ``"found"``, ``"budget"``, ``"time"`` or ``"exhausted"`` (the method
        ended on its own).
    rules : str
        The rule file or table name, as given (replay commands use it).
    interrupted : int
        Simulations stopped by the time limit before they ended (0 or 1; not
        counted in ``examples`` nor in ``outcomes``, never judged).
    """

    method: str
    properties: tuple[str, ...]
    space: SearchSpace
    examples: int
    search_examples: int
    shrink_examples: int
    seconds: float
    seed: int
    budget: int | None
    time_s: float | None
    counterexample: Counterexample | None
    stopped_by: str
    rules: str
    dt: float = 0.02
    t_max: float = 120.0
    cache_hits: int = 0
    outcomes: Mapping[str, int] = field(default_factory=dict)
    interrupted: int = 0

    @property
    def found(self) -> bool:
        return self.counterexample is not None

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` document."""
        return {
            "rules": self.rules,
            "method": self.method,
            "property": list(self.properties),
            "space": self.space.to_json(),
            "examples": self.examples,
            "search_examples": self.search_examples,
            "shrink_examples": self.shrink_examples,
            "seconds": round(self.seconds, 3),
            "seed": self.seed,
            "budget": self.budget,
            "time_s": self.time_s,
            "dt": self.dt,
            "t_max": self.t_max,
            "stopped_by": self.stopped_by,
            "interrupted": self.interrupted,
            "outcomes": dict(self.outcomes),
            "counterexample": None if self.counterexample is None
            else self.counterexample.to_json(),
        }


def scenario_json(sc: Scenario) -> dict[str, Any]:
    """A :class:`Scenario` as plain data."""
    return {"d": sc.d, "p": sc.p, "noise": sc.noise, "seed": sc.seed, "faults": list(sc.faults),
            "world": {k: (list(v) if isinstance(v, tuple) else v) for k, v in sc.world.items()},
            "dt": sc.dt, "t_max": sc.t_max}


class Runner:
    """Simulates points of a space against a table, with a cache and the budgets.

    Parameters
    ----------
    table : Table
    rules : str
        Name of the rule file as given (for replay commands and cache keys).
    space : SearchSpace
    properties : sequence of str
    budget, time_s, shrink_budget : limits (see :func:`search`)
    judge : PropertyJudge
    dt, t_max : float
        Simulation parameters (the same for the search and the replay).
    """

    def __init__(self, table: Table, rules: str, space: SearchSpace,
                 properties: Sequence[str], *, budget: int | None, time_s: float | None,
                 shrink_budget: int, judge: PropertyJudge, dt: float, t_max: float,
                 on_eval: Callable[[Evaluation], None] | None = None,
                 controller: Callable[[Table], TableController] | None = None) -> None:
        self.table, self.rules, self.space = table, rules, space
        self.properties = tuple(properties)
        self.budget, self.time_s, self.shrink_budget = budget, time_s, shrink_budget
        self.judge, self.dt, self.t_max = judge, dt, t_max
        self.cache: dict[str, Evaluation] = {}
        self.sims = self.search_sims = self.shrink_sims = self.hits = 0
        self.shrinking = False
        self.stopped_by = "exhausted"
        self.first: Evaluation | None = None
        self.on_eval = on_eval
        self.controller = controller
        self.outcomes: dict[str, int] = {}
        self.interrupted = 0
        self.t0 = time.perf_counter()
        #: wall-clock deadline of every simulation (``time.perf_counter`` value)
        self.deadline = None if time_s is None else self.t0 + time_s

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def _check_limits(self) -> None:
        if self.time_s is not None and self.elapsed() >= self.time_s:
            self.stopped_by = "time"
            raise _Stop
        if self.shrinking:
            if self.shrink_sims >= self.shrink_budget:
                self.stopped_by = "found"
                raise _Stop
        elif self.budget is not None and self.search_sims >= self.budget:
            self.stopped_by = "budget"
            raise _Stop

    def evaluate(self, values: Mapping[str, Any]) -> Evaluation:
        """Simulate (or recall) one point; raises ``_Stop`` past a limit."""
        sc = self.space.scenario(values, dt=self.dt, t_max=self.t_max)
        key = sc.replay_command(self.rules)
        hit = self.cache.get(key)
        if hit is not None:
            self.hits += 1
            return hit
        self._check_limits()
        started = time.perf_counter()
        engine = None if self.controller is None else self.controller(self.table)
        outcome = simulate(self.table, sc, record=False, deadline=self.deadline,
                           controller=engine)
        seconds = time.perf_counter() - started
        if outcome.kind == "stopped":  # the time limit passed inside the simulation
            self.interrupted += 1
            self.stopped_by = "time"
            raise _Stop
        self.sims += 1
        if self.shrinking:
            self.shrink_sims += 1
        else:
            self.search_sims += 1
        self.outcomes[outcome.kind] = self.outcomes.get(outcome.kind, 0) + 1
        ev = Evaluation(dict(values), sc, outcome, self.judge.judge(sc, outcome), self.sims,
                        seconds)
        self.cache[key] = ev
        if self.on_eval is not None:
            self.on_eval(ev)
        return ev

    def violation(self, ev: Evaluation) -> Violation | None:
        return ev.judgement.violated(self.properties)

    def note_found(self, ev: Evaluation) -> None:
        if self.first is None:
            self.first = ev
            self.shrinking = True

    def record(self, ev: Evaluation) -> Outcome:
        """The recorded re-run of ``ev`` (its trace, for the report).

        Under a time limit the re-run may pass it by at most ``2 * ev.seconds +
        REPLAY_GRACE_S``; cut off there, ``ev``'s own (unrecorded) outcome is
        returned.
        """
        deadline = None
        if self.deadline is not None:
            deadline = (max(self.deadline, time.perf_counter()) + 2 * ev.seconds
                        + REPLAY_GRACE_S)
        recorded = simulate(self.table, ev.scenario, record=True, deadline=deadline)
        if recorded.kind == "stopped":
            return ev.outcome
        if recorded.final_pose != ev.outcome.final_pose:  # pragma: no cover - determinism
            raise RuntimeError("the recorded re-run differs from the search run: "
                               "the simulation is not deterministic")
        return recorded


# -- methods -------------------------------------------------------------------------


def _db_key(rules: str, table: Table, space: SearchSpace, properties: Sequence[str]) -> bytes:
    blob = json.dumps({"table": table.id, "rules": Path(rules).name, "space": space.to_json(),
                       "properties": sorted(properties)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).digest()


def _run_hypothesis(runner: Runner, seed: int, db: str | None) -> Evaluation | None:
    from hypothesis import HealthCheck, Phase, Verbosity, given, settings, target
    from hypothesis import seed as hseed
    from hypothesis.database import DirectoryBasedExampleDatabase

    locked: list[str] = []
    best: list[Evaluation] = []
    props = runner.properties
    use_clearance = "no-collision" in props
    # Hypothesis counts test cases, not simulations (a case can map to a point seen
    # before): let it generate more cases and stop it at the simulation budget.
    max_examples = 10 * runner.budget if runner.budget is not None else 10**8

    @settings(
        database=DirectoryBasedExampleDatabase(db) if db else None,
        max_examples=max(1, max_examples),
        deadline=None,
        derandomize=False,
        phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink),
        suppress_health_check=list(HealthCheck),
        verbosity=Verbosity.quiet,
        report_multiple_bugs=False,
    )
    @given(runner.space.strategy())
    def probe(values: dict[str, Any]) -> None:
        ev = runner.evaluate(values)
        j = ev.judgement
        if use_clearance:
            target(-min(j.clearance, 1e6), label="negative clearance [mm]")
        score = j.score(props)
        if math.isfinite(score):
            target(-score, label="negative robustness")
        v = runner.violation(ev)
        if v is None:
            return
        if not locked:
            locked.append(v.property)
        if locked[0] in {x.property for x in j.violations}:
            best[:] = [ev]
            runner.note_found(ev)
            raise _Found(v.property)

    if db:
        # ``@seed`` (like ``derandomize``) switches the database off; with --db the
        # seed is set the way ``@seed`` sets it, keeping the database (``find`` also
        # sets the key attribute below).
        test = probe
        test._hypothesis_internal_use_seed = seed
    else:
        test = hseed(seed)(probe)
    test._hypothesis_internal_database_key = _db_key(
        runner.rules, runner.table, runner.space, props)
    try:
        test()
    except _Found:
        runner.stopped_by = "found"
    except _Stop:
        pass
    return best[0] if best else None


def _run_random(runner: Runner, seed: int) -> Evaluation | None:
    rng = np.random.default_rng(seed)
    n = runner.space.n_unit
    try:
        while True:
            values = runner.space.decode(rng.random(n).tolist())
            ev = runner.evaluate(values)
            if runner.violation(ev) is not None:
                runner.note_found(ev)
                runner.stopped_by = "found"
                return ev
            if n == 0:
                runner.stopped_by = "exhausted"
                return None
    except _Stop:
        return None


class _GuidedFound(Exception):
    pass


def _run_guided(runner: Runner, seed: int, popsize: int = 5) -> Evaluation | None:
    from scipy.optimize import differential_evolution

    n = runner.space.n_unit
    props = runner.properties
    found: list[Evaluation] = []

    def objective(u: np.ndarray) -> float:
        ev = runner.evaluate(runner.space.decode(u.tolist()))
        if runner.violation(ev) is not None:
            found.append(ev)
            raise _GuidedFound
        score = ev.judgement.score(props)
        return score if math.isfinite(score) else 1e3

    restart = 0
    try:
        if n == 0:  # nothing to optimise: the one point of the space
            objective(np.zeros(0))
            return None
        while True:
            differential_evolution(
                objective, bounds=[(0.0, 1.0)] * n, seed=seed + 7919 * restart,
                popsize=popsize, maxiter=1000, tol=1e-6, atol=1e-9, polish=False,
                init="latinhypercube", updating="immediate", mutation=(0.5, 1.0),
                recombination=0.7,
            )
            restart += 1
    except _GuidedFound:
        runner.note_found(found[0])
        runner.stopped_by = "found"
        return found[0]
    except _Stop:
        return None

def search(
    table: Table,
    rules: str,
    space: SearchSpace,
    *,
    method: str = "hypothesis",
    properties: Sequence[str] = PROPERTIES,
    budget: int | None = 100,
    time_s: float | None = None,
    seed: int = 0,
    db: str | None = None,
    shrink_budget: int = 100,
    refusal_margin: float | None = None,
    dt: float = 0.02,
    t_max: float = 120.0,
    on_eval: Callable[[Evaluation], None] | None = None,
    controller: Callable[[Table], TableController] | None = None,
) -> SearchResult:
    """Search ``space`` for a run of ``table`` violating one of ``properties``.

    Parameters
    ----------
    table : Table
        The loaded rule table.
    rules : str
        How the user named it (file path or bundled name), used in replay commands.
    space : SearchSpace
    method : {"hypothesis", "random", "guided"}
    properties : sequence of str
        Subset of :data:`~verify.search_props.PROPERTIES`.
    budget : int or None
        Simulations of the search phase at most (``None``: unlimited; then give ``time_s``).
    time_s : float or None
        Wall-time limit [s] of the whole search, shrinking included.
    seed : int
        Seed of the method's randomness (Hypothesis' ``@seed``, numpy, scipy).
    db : str or None
        Hypothesis example-database directory (``None``: no database).
    shrink_budget : int
        Simulations of the shrinking phase at most (hypothesis only).
    refusal_margin : float or None
        Margin of ``refusal-sound`` [mm] (default: see :mod:`verify.search_props`).
    dt, t_max : float
        Simulator step and time limit [s] (the replay command carries them).
    on_eval : callable, optional
        Called with every new :class:`Evaluation` (progress, benchmarks).
    controller : callable, optional
        Builds the reference engine of each simulation (default
        ``TableController(table, record=False)``); ``baliza report`` passes one that
        records the ticks for its coverage.

    Returns
    -------
    SearchResult
    """
    _check_arguments(method, properties, budget, time_s)
    judge = PropertyJudge(table, refusal_margin)
    runner = Runner(table, rules, space, properties, budget=budget, time_s=time_s,
                    shrink_budget=shrink_budget, judge=judge, dt=dt, t_max=t_max,
                    on_eval=on_eval, controller=controller)
    best = _run_method(runner, method, seed, db)
    cex = None if best is None else _counterexample(runner, best)
    stopped = runner.stopped_by if cex is None else "found"
    return SearchResult(method, tuple(properties), space, runner.sims, runner.search_sims,
                        runner.shrink_sims, runner.elapsed(), seed, budget, time_s, cex,
                        stopped, rules, dt, t_max, runner.hits, dict(runner.outcomes),
                        runner.interrupted)


def _check_arguments(method: str, properties: Sequence[str], budget: int | None,
                     time_s: float | None) -> None:
    """Refuse the arguments :func:`search` cannot run with (``ValueError``)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; one of {', '.join(METHODS)}")
    unknown = [p for p in properties if p not in PROPERTIES]
    if unknown or not properties:
        raise ValueError(f"unknown property {unknown[0] if unknown else ''!r}; "
                         f"one of {', '.join(PROPERTIES)}")
    if budget is None and time_s is None:
        raise ValueError("give a budget (simulations) or a time limit (seconds)")
    if budget is not None and budget < 1:
        raise ValueError("the budget must be at least 1 simulation")


def _run_method(runner: Runner, method: str, seed: int, db: str | None) -> Evaluation | None:
    """Run ``method``; the point it ends on (``None``: no counterexample)."""
    if method == "hypothesis":
        return _run_hypothesis(runner, seed, db)
    if method == "random":
        return _run_random(runner, seed)
    return _run_guided(runner, seed)


def _counterexample(runner: Runner, best: Evaluation) -> Counterexample:
    """The counterexample of ``best``: the property first violated, the recorded run."""
    assert runner.first is not None
    primary = runner.violation(runner.first)
    assert primary is not None
    v = next((x for x in best.judgement.violations if x.property == primary.property),
             primary)
    recorded = runner.record(best)
    return Counterexample(v.property, v.message, runner.space.searched(best.values),
                          best.scenario, recorded, best.scenario.replay_command(runner.rules),
                          runner.first.index, best is not runner.first)


__all__ = ["METHODS", "Counterexample", "Evaluation", "Runner", "SearchResult",
           "counterexample_report", "fired_rules", "format_result", "plot_counterexample",
           "replay", "scenario_json", "search"]

