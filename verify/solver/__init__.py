"""The z3 side of the checks: a rule table judged by itself, symbolically.

Owns the translation of rule expressions into z3 terms and everything decided
with it on the table alone (no simulator):

* :mod:`.encode` -- the one expression-to-z3 translator (:class:`~.encode.Ctx`:
  exact where possible, partial-operation obligations), with its two ways of
  treating trigonometry: sound lemmas (:mod:`.lemmas`, the checks of a table)
  or exactly, angles as (sin, cos) pairs (:mod:`.angles`, the geometry's
  proofs); :mod:`.numerals` converts between floats and z3 numerals;
* :mod:`.options` -- the knobs of the checks (:class:`~.options.Options`: BMC
  depth, induction bound, ``rlimit`` budget, environment assumptions) and the
  budgeted solvers;
* :mod:`.transition` -- the table as an extended state machine: one tick
  (:class:`~.transition.Encoder`) and the unrolling from the initial state;
* :mod:`.properties` -- invariants, register ranges, unreachable states and the
  auxiliary lemmas of the induction;
* :mod:`.replay` -- every witness replayed on the reference engine in floats;
* :mod:`.induction` -- Houdini and k-induction;
* :mod:`.analysis` -- reachability and invariants (BMC, then induction) and the
  sound over-approximation of the reachable set the other checks start from;
* :mod:`.guards`, :mod:`.partial`, :mod:`.outputs` -- guards with priority
  (dead, shadowed, overlap, gap) and vacuity; partial operations; declared
  output ranges;
* :mod:`.structural` -- facts of the transition graph and the declarations.

Every term and solver of one run lives in one ``z3.Context`` made for that run
and passed explicitly (never z3's default context), so verdicts do not depend on
what ran before in the process.

May import ``baliza.rules``, ``baliza.fsm`` (the engine that replays witnesses),
``baliza.verify.results`` and ``baliza.verify.budget`` (tests/test_layering.py);
never the simulator, the other judges or the command line.
"""
