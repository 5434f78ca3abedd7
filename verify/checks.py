"""Run every check on a table and collect a :class:`verify.results.Report`.

Order: structural (graph, declarations) -> reachability, induction and BMC of the
invariants (:mod:`verify.bmc`) -> guards and vacuity (:mod:`verify.guards`) ->
partial operations (:mod:`verify.partial`) -> declared output ranges
(:mod:`verify.outputs`) -> geometry (:mod:`verify.geometry`,
when that module exists) -> closed-loop search (:func:`closed_loop_results`, a hook).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rules.model import Table

from .bmc import Analysis, Options
from .results import Report, Result


def geometry_hook(table: Table, replay: bool = True,
                  options: Options | None = None) -> list[Result]:
    """Results of ``verify.geometry.geometry_results`` (Eq. 1 / Eq. 5), with the
    per-query budget of ``options`` (``rlimit``, ``timeout`` backstop), or none while
    that module does not exist yet."""
    try:
        from . import geometry  # type: ignore[attr-defined,unused-ignore]

        fn: Callable[..., list[Result]] = geometry.geometry_results
    except (ImportError, AttributeError):
        return []
    if options is None:
        return list(fn(table, replay=replay))
    return list(fn(table, replay=replay, rlimit=options.rlimit, timeout_s=options.timeout))


def closed_loop_results(table: Table, *, seconds: float = 0.0) -> list[Result]:
    """Hook for ``baliza verify``: a short closed-loop counterexample search.

    Returns no results yet; a search module plugs in here (its results must follow
    the same verdict rules: ``violated`` only for a replayed, confirmed run).
    """
    return []


def run_checks(table: Table, options: Options | None = None, *, geometry: bool = False,
               closed_loop: bool = False) -> Report:
    """Every check of ``table``; ``geometry``/``closed_loop`` add those families."""
    from .guards import guard_results, vacuity_results
    from .outputs import output_range_results
    from .partial import partial_results
    from .structural import structural_results

    t0 = time.perf_counter()
    opts = options or Options()
    results: list[Result] = list(structural_results(table))
    an = Analysis(table, opts)
    an.run()
    from .bmc import results as bmc_results

    results += bmc_results(an)
    results += guard_results(table, an)
    results += vacuity_results(table, an)
    results += partial_results(table, an)
    results += output_range_results(table, an)
    if geometry:
        results += geometry_hook(table, options=opts)
    if closed_loop:
        results += closed_loop_results(table)
    return Report(table.id, table.file, results, time.perf_counter() - t0)
