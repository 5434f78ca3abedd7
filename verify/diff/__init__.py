"""``baliza diff``: what changed between two rule tables, and whether it matters.

:func:`diff_tables` compares two loaded sides (:func:`load_side`: a bundled table
name, a path, or ``REV:PATH`` in git) and returns a :class:`DiffReport`:

1. declarations and structure (:mod:`.structure`): vehicle, params, derived
   constants, inputs, registers, outputs with their values in both; states and
   transitions added, removed, renamed, moved or edited;
2. behaviour (:mod:`.behaviour`): per state, by z3 with the verifier's one
   translator, every way the tables can behave differently, each with a witness
   replayed by both reference engines, or a proof that there is none; then
   whether each difference is reachable;
3. verdicts (:mod:`.verdicts`): the results of ``baliza check`` that changed;
4. closed loop (:mod:`.closedloop`, optional): both tables swept over one (d, p)
   grid by the batch kernel, the cells whose outcome changed.

May import every judge (it runs ``check``); it renders nothing itself
(:mod:`.render` does, for the command line).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import z3

from baliza.verify.diff.model import (
    KINDS,
    ClosedLoopDiff,
    Difference,
    DiffReport,
    Equivalence,
    SideInfo,
)
from baliza.verify.diff.source import Side, load_side
from baliza.verify.diff.verdicts import Checker
from baliza.verify.results import Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.options import Options

__all__ = ["KINDS", "DiffReport", "Difference", "Side", "diff_tables", "load_side"]


def _info(s: Side) -> SideInfo:
    return SideInfo(s.spec, s.file, s.table.id, s.revision)


def diff_tables(old: Side, new: Side, options: Options | None = None, *,
                verdicts: bool = True, reachable: bool = True,
                closed_loop: tuple[Sequence[float], Sequence[float]] | None = None,
                plot: str | None = None, checker: Checker | None = None,
                strict: bool = False) -> DiffReport:
    """Compare ``old`` with ``new`` (see the module docstring).

    Parameters
    ----------
    old, new : Side
    options : Options
        Solver budgets and the BMC depth of the reachability question (as ``check``).
    verdicts : bool
        Run ``check`` on both and list the changed verdicts.
    reachable : bool
        Decide whether each local difference is reachable (needs the analyses of
        both tables, which ``verdicts`` computes anyway); without it the report
        never proves equality.
    closed_loop : (d values, p values) [mm], optional
        Sweep both tables over this grid (:func:`.closedloop.closed_loop_diff`);
        ``plot`` draws the difference map.
    checker : callable, optional
        ``(table, options) -> (results, analysis)`` instead of
        :func:`baliza.verify.checks.check_analysis`.
    strict : bool
        Declaration, structure and verdict changes count as differences too.
    """
    from baliza.verify.diff.behaviour import local, reachability
    from baliza.verify.diff.structure import (
        declaration_changes,
        pair,
        property_changes,
        structure_changes,
    )
    from baliza.verify.diff.verdicts import checked, verdict_changes

    t0 = time.perf_counter()
    opts = options or Options()
    p = pair(old.table, new.table)
    changes = declaration_changes(old, new) + structure_changes(old, new, p) + \
        property_changes(old, new)
    analyses: tuple[Analysis, Analysis] | None = None
    vchanges = None
    if verdicts or reachable:
        ra, aa = checked(old.table, opts, checker)
        # the same text is the same table: its analysis serves both sides
        rb, ab = (ra, aa) if new.text == old.text else checked(new.table, opts, checker)
        analyses = (aa, ab)
        if verdicts:
            vchanges = verdict_changes(ra, rb)
    loc = local(old, new, p, opts, z3.Context(), analyses if reachable else None)
    if reachable:
        states, diffs, eq = reachability(old, new, p, opts, loc, analyses)
    else:
        states, diffs = loc.states, loc.differences
        found = any(d.verdict is Verdict.VIOLATED for d in diffs)
        eq = Equivalence(Verdict.VIOLATED if found else Verdict.UNKNOWN,
                         "local differences only (reachability not analysed)", 0)
    cl: ClosedLoopDiff | None = None
    if closed_loop is not None:
        from baliza.verify.diff.closedloop import closed_loop_diff

        cl = closed_loop_diff(old, new, closed_loop[0], closed_loop[1], plot=plot)
    return DiffReport(_info(old), _info(new), changes, states, diffs, eq, vchanges, cl,
                      time.perf_counter() - t0, strict)
