"""The closed loop by search: a table driving the simulator, and counterexamples to it.

Owns the bridge from a table to a simulation (:mod:`.world`: the paper layout,
:class:`~baliza.verify.closedloop.world.Scenario` and its replay command, the
table's acceptance criteria), the space searched (:mod:`.space`, with its
dimensions in :mod:`.dimensions`, its entries in :mod:`.entries` and its files in
:mod:`.spacefile`), the properties judged on every run (:mod:`.properties`) and the
searches themselves (:mod:`.search`: hypothesis, uniform random, optimisation-guided;
every counterexample comes with the ``baliza sim`` command that replays it;
:mod:`.report` describes it). A search is
not a proof: no counterexample is reported as ``unknown``, never ``proved``.
May import ``baliza.rules``, ``baliza.fsm``, ``baliza.sim``,
``baliza.verify.results`` and ``baliza.verify.budget``.
"""
