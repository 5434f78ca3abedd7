"""The judges: everything that turns a rule table into verdicts.

Subpackages, each named for what it judges (what each may import is checked by
``tests/test_layering.py``):

``baliza.verify.solver``
    The table itself, by z3: structure, guards with priority, partial operations,
    output ranges, reachability and invariants (BMC and k-induction), and the one
    expression-to-z3 translator.
``baliza.verify.geometry``
    The ideal S of Eq. 1 / Eq. 5: continuous-time arc exits on perfect readings,
    proved with exact trigonometry, and the feasibility boundary p*(d).
``baliza.verify.closedloop``
    The closed loop by search: the table in the simulator on the paper layout, the
    search space, the properties judged on each run, and hypothesis / random /
    guided counterexample search.
``baliza.verify.sweep``
    Many closed-loop runs at once (the batch kernel), the (d, p) grid of Fig. 9,
    its executors (local processes, Dask) and the outcome map.
``baliza.verify.report``
    The report formats: text, JSON (with its schema), SARIF 2.1.0, JUnit.
``baliza.verify.diff``
    Two tables against each other (``baliza diff``): changed declarations, per-state
    behaviour by z3 with replayed witnesses, reachability, changed ``check``
    verdicts, the closed-loop change map; its own report formats and JSON schema.

Shared by all: :mod:`baliza.verify.results` (``Verdict``, ``Location``, ``Result``,
``Report``) and :mod:`baliza.verify.budget` (the deterministic solver budgets);
:mod:`baliza.verify.checks` runs the families of ``baliza check`` and ``verify``.
The package imports ``baliza.rules``, ``baliza.fsm`` and ``baliza.sim``, never the
command line.
"""
