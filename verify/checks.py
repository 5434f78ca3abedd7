"""Run every check on a table and collect a :class:`verify.results.Report`.

Order: structural (graph, declarations) -> reachability, induction and BMC of the
invariants (:mod:`verify.solver.analysis`) -> guards and vacuity (:mod:`verify.solver.guards`)
-> partial operations (:mod:`verify.solver.partial`) -> declared output ranges
(:mod:`verify.solver.outputs`) -> liveness (:mod:`verify.solver.liveness`) -> blame
(:mod:`verify.blame`: related locations, causes) -> geometry (:mod:`verify.geometry`,
when that module exists) -> closed-loop search (:func:`closed_loop_results`, a hook).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import z3

from baliza.rules.model import Table
from baliza.verify.blame import fired_steps
from baliza.verify.budget import CERTIFY_CELLS, SEARCH_BUDGET
from baliza.verify.progress import note
from baliza.verify.results import Location, Related, Report, Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.analysis import results as bmc_results
from baliza.verify.solver.options import Options


def geometry_hook(table: Table, replay: bool = True,
                  options: Options | None = None) -> list[Result]:
    """Results of :func:`baliza.verify.geometry.geometry_results` (Eq. 1 / Eq. 5), with
    the per-query budget of ``options`` (``rlimit``, ``timeout`` backstop)."""
    from baliza.verify.geometry import geometry_results

    if options is None:
        return list(geometry_results(table, replay=replay))
    return list(geometry_results(table, replay=replay, rlimit=options.rlimit,
                                 timeout_s=options.timeout))

#: Space preset of that search (:data:`verify.closedloop.space.PRESETS`).
SEARCH_SPACE = "paper"


def _closed_loop_location(table: Table, prop: str, outcome: Any,
                          fired: list[dict[str, Any]]) -> Location:
    """The table line most related to a closed-loop counterexample: the transition
    that caused it (for an acceptance failure the last one before the end, i.e.
    the one that entered the state the final transition left; for a collision the
    one fired last before it; else the last fired), else the table itself."""
    last = None
    if prop == "no-collision" and outcome.collision is not None:
        last = outcome.collision.last_transition
    if not last and fired:
        finals = {s.name for s in table.states if s.final}
        end = len(fired) - 1
        if prop == "acceptance" and len(fired) > 1 and fired[end]["to"] in finals:
            end -= 1
        last = fired[end]["rule"]
    for t in table.transitions:
        if t.id == last:
            return Location.of(t.loc)
    return Location.of(table.loc)


def _criteria_related(table: Table, outcome: Any) -> tuple[tuple[Related, ...], str]:
    """The acceptance criteria a run misses, as related locations with the measured
    value and the threshold, and the same in words."""
    from baliza.verify.closedloop.properties import PropertyJudge

    values = PropertyJudge(table).criterion_values(outcome)
    out, words = [], []
    for c in table.acceptance:
        if outcome.acceptance.criteria.get(c.id, True):
            continue
        if c.id in values:
            measured, op, threshold = values[c.id]
            what = (f"criterion {c.id} ({c.expr}) missed: measured {measured:.6g}, "
                    f"threshold {op} {threshold:.6g}")
        else:
            what = f"criterion {c.id} ({c.expr}) missed"
        out.append(Related(Location.of(c.loc), what))
        words.append(what)
    return tuple(out), "; ".join(words)


def closed_loop_results(table: Table, rules: str | None = None, *,
                        budget: int = SEARCH_BUDGET, seed: int = 0,
                        space: str = SEARCH_SPACE,
                        on_eval: Callable[[Any], None] | None = None,
                        controller: Callable[[Table], Any] | None = None) -> list[Result]:
    """A short closed-loop counterexample search for ``baliza verify``.

    ``verify.closedloop.search.search`` by the ``hypothesis`` method with ``seed``, at most
    ``budget`` simulations of the search phase (and as many shrinking) over the
    ``space`` preset, attacking every property. Deterministic: the budget counts
    simulations, never seconds. ``rules`` is how the user named the table (the
    replay command uses it; default: its file).

    * A counterexample (replayed and confirmed by the search) is one ``violated``
      error ``closed-loop.<property>``; the witness has the values, the
      ``baliza sim`` replay command, the rules fired and the final pose.
    * No counterexample is **not** a proof: one ``unknown`` result of severity
      ``info`` (it neither fails the run nor makes it inconclusive) saying how much
      was searched. ``proved`` stays reserved for proofs.
    * ``budget`` 0 disables the search (no results).

    ``on_eval`` is called with every simulation the search runs (a
    :class:`verify.closedloop.search.Evaluation`) and ``controller`` builds the
    engine of each (``baliza report`` records their ticks for its coverage).
    """
    if budget <= 0:
        return []
    from baliza.verify.closedloop.search import fired_rules, search
    from baliza.verify.closedloop.space import SpaceError, preset_space

    t0 = time.perf_counter()
    name = rules if rules is not None else table.file
    try:
        sp = preset_space(space, table)
    except SpaceError as exc:
        return [Result("closed-loop.search", "closed-loop.search", Verdict.UNKNOWN,
                       Location.of(table.loc), f"closed-loop search not run: {exc}",
                       severity="info", seconds=time.perf_counter() - t0)]
    res = search(table, name, sp, method="hypothesis", budget=budget, seed=seed,
                 shrink_budget=budget, on_eval=on_eval, controller=controller)
    details = {"method": res.method, "seed": seed, "budget": budget, "space": sp.preset,
               "simulations": res.examples, "search_simulations": res.search_examples,
               "shrink_simulations": res.shrink_examples, "stopped_by": res.stopped_by}
    cex = res.counterexample
    if cex is None:
        return [Result(
            "closed-loop.search", "closed-loop.search", Verdict.UNKNOWN,
            Location.of(table.loc),
            f"searched {res.examples} simulations of space {sp.preset} "
            f"({sp.describe()}): no counterexample (a search is not a proof)",
            severity="info", seconds=time.perf_counter() - t0, details=details)]
    out = cex.outcome
    fired = fired_rules(out)
    data = out.to_json()
    witness = {
        "values": {k: (list(v) if isinstance(v, tuple) else v) for k, v in cex.values.items()},
        "replay": cex.replay,
        "outcome": out.kind,
        "rules_fired": fired,
        "final_pose": data["final_pose"],
        "min_clearance_mm": data["min_clearance_mm"],
        "acceptance": dict(out.acceptance.criteria),
    }
    related = fired_steps(table, fired)
    missed = ""
    if cex.property == "acceptance":
        crit, missed = _criteria_related(table, out)
        related += crit
        missed = f"; {missed}" if missed else ""
    return [Result(
        f"closed-loop.{cex.property}", f"closed-loop.{cex.property}", Verdict.VIOLATED,
        _closed_loop_location(table, cex.property, out, fired),
        f"{cex.message}{missed} (found by a search of {res.examples} simulations of space "
        f"{sp.preset}, seed {seed}; replay: {cex.replay})",
        witness=witness, severity="error", seconds=time.perf_counter() - t0,
        details=details, related=related)]


def certificate_results(table: Table, rules: str | None = None, *,
                        cells: int = CERTIFY_CELLS) -> list[Result]:
    """The coarse certificate of ``baliza verify``: ``cells`` cells of 2.5 mm spread over
    the section-5 domain (:func:`verify.certify.cells.spread_boxes`), each certified
    for every run in it (every d, p of the cell, start 239..241 mm, every scan phase,
    noise-free) by :func:`verify.certify.cells.certify`; the budget counts cells,
    never seconds.

    * a ``violated`` cell: one error ``closed-loop.certify`` with the reference run
      that collides, errs or breaks an invariant, and its ``baliza sim`` command;
    * otherwise one ``info`` result: ``proved`` when every cell is decided (the
      message says for which cells and verdicts: a proof for those cells only, the
      whole domain is ``baliza certify``), ``unknown`` with the reasons if not;
    * ``cells`` 0 disables it; a table the certificate cannot run (inputs it does not
      know) gives an ``info`` unknown saying why.
    """
    if cells <= 0:
        return []
    from baliza.verify.certify.cells import (
        CertifySpec,
        certify,
        default_domain,
        spread_boxes,
    )

    t0 = time.perf_counter()
    name = rules if rules is not None else table.file
    loc = Location.of(table.loc)
    try:
        d, p = default_domain(table)
        # no fine pass: the coarse certificate stays within the verifier's time budget
        spec = CertifySpec(name, d, p, cell=2.5, min_cell=2.5, witness_runs=6,
                           chunk=max(1, cells), fine_pass=False)
        res = certify(spec, table, boxes=spread_boxes(spec, cells), workers=1)
    except (KeyError, ValueError) as exc:
        return [Result("closed-loop.certify", "closed-loop.certify", Verdict.UNKNOWN, loc,
                       f"coarse certificate not run: {exc}", severity="info",
                       seconds=time.perf_counter() - t0)]
    data = res.to_json()
    details = {"cells": [{k: v for k, v in cell.items() if k != "worst"}
                         for cell in data["cells"]],
               "counts": data["counts"], "whole_domain": f"baliza certify {name}"}
    secs = time.perf_counter() - t0

    def where(cell: Any) -> str:
        d0, d1, p0, p1 = cell.box
        return f"d {d0:g}..{d1:g}, p {p0:g}..{p1:g} mm"

    bad = [x for x in res.cells if x.verdict == "violated"]
    if bad:
        w = bad[0].witness or {}
        return [Result("closed-loop.certify", "closed-loop.certify", Verdict.VIOLATED, loc,
                       f"coarse certificate: {len(bad)} of {len(res.cells)} cells violated; "
                       f"{where(bad[0])}: {bad[0].reason} (replay: {w.get('replay')})",
                       witness=w, severity="error", seconds=secs, details=details)]
    counts = ", ".join(f"{v} {n}" for v, n in data["counts"].items() if n)
    undecided = [x for x in res.cells if x.verdict == "unknown"]
    if undecided:
        return [Result("closed-loop.certify", "closed-loop.certify", Verdict.UNKNOWN, loc,
                       f"coarse certificate of {len(res.cells)} cells of 2.5 mm ({counts}); "
                       f"{where(undecided[0])}: {undecided[0].reason}", severity="info",
                       seconds=secs, details=details)]
    return [Result("closed-loop.certify", "closed-loop.certify", Verdict.PROVED, loc,
                   f"coarse certificate: every run of {len(res.cells)} cells of 2.5 mm spread "
                   f"over the domain is decided ({counts}); a proof for these cells only "
                   f"(the whole domain: baliza certify {name})", severity="info",
                   seconds=secs, details=details)]


def check_results(table: Table, options: Options | None = None,
                  timing: dict[str, float] | None = None) -> list[Result]:
    """The results of ``baliza check``: structure, then the z3 analysis (reachability,
    invariants, guards, vacuity, partial operations, output ranges, liveness) in a
    z3 context of its own, so that the verdicts do not depend on what ran before in
    the process; then :func:`baliza.verify.blame.blame` (related locations, causes).

    ``timing``, when given, receives the wall time of each phase [s], in order."""
    return check_analysis(table, options, timing)[0]


def check_analysis(table: Table, options: Options | None = None,
                   timing: dict[str, float] | None = None) -> tuple[list[Result], Analysis]:
    """:func:`check_results` and the :class:`~verify.solver.analysis.Analysis` they were
    computed from (its proved properties over-approximate the reachable
    configurations; ``baliza diff`` builds on them)."""
    from baliza.verify.blame import blame
    from baliza.verify.solver.guards import guard_results, vacuity_results
    from baliza.verify.solver.liveness import liveness_results
    from baliza.verify.solver.outputs import output_range_results
    from baliza.verify.solver.partial import partial_results
    from baliza.verify.solver.structural import structural_results

    opts = options or Options()
    times: dict[str, float] = {} if timing is None else timing
    t0 = time.perf_counter()

    phases = ("structure", "analysis", "guards", "vacuity", "partial", "outputs", "liveness")

    def lap(name: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        times[name] = times.get(name, 0.0) + now - t0
        t0 = now
        done = phases.index(name) + 1 if name in phases else len(phases)
        note("check", done, len(phases))

    note("check", 0, len(phases))
    results: list[Result] = list(structural_results(table))
    lap("structure")
    an = Analysis(table, opts, z3.Context())
    an.run()
    results += bmc_results(an)
    times.update(an.timing)
    t0 = time.perf_counter()
    note("check", 2, len(phases))
    results += guard_results(table, an)
    lap("guards")
    results += vacuity_results(table, an)
    lap("vacuity")
    results += partial_results(table, an)
    lap("partial")
    results += output_range_results(table, an)
    lap("outputs")
    # last: its queries must not change the term numbering the checks above saw
    results += liveness_results(table, an, {r.id: r for r in results})
    lap("liveness")
    return blame(table, results), an


def run_checks(table: Table, options: Options | None = None, *, geometry: bool = False,
               closed_loop: bool = False, rules: str | None = None,
               search_budget: int = SEARCH_BUDGET, search_seed: int = 0,
               certify_cells: int = 0, strict: bool = False,
               on_eval: Callable[[Any], None] | None = None,
               controller: Callable[[Table], Any] | None = None) -> Report:
    """Every check of ``table`` (:func:`check_results`); ``geometry``/``closed_loop``
    add those families (``rules``, ``search_budget``, ``search_seed``: see
    :func:`closed_loop_results`; ``strict``: warnings decide the verdict too;
    ``on_eval``, ``controller``: see :func:`closed_loop_results`)."""
    t0 = time.perf_counter()
    opts = options or Options()
    timing: dict[str, float] = {}
    results = check_results(table, opts, timing)
    if geometry:
        t1 = time.perf_counter()
        results += geometry_hook(table, options=opts)
        timing["geometry"] = time.perf_counter() - t1
    if closed_loop:
        t1 = time.perf_counter()
        results += closed_loop_results(table, rules, budget=search_budget, seed=search_seed,
                                       on_eval=on_eval, controller=controller)
        timing["closed-loop"] = time.perf_counter() - t1
    if certify_cells > 0:
        t1 = time.perf_counter()
        results += certificate_results(table, rules, cells=certify_cells)
        timing["certify"] = time.perf_counter() - t1
    return Report(table.id, table.file, results, time.perf_counter() - t0, strict=strict,
                  groups=tuple(timing.items()))
