"""Default budgets of the z3 queries (no z3 import: the CLI parser reads them).

``DEFAULT_RLIMIT``
    Deterministic budget of one solver query, in z3 resource units (``rlimit``).
    z3 counts it from the start of each ``check`` call (the ``rlimit count``
    statistic itself is cumulative per context), so a query's verdict does not
    depend on the machine, its load, or the queries before it on the same
    solver. The largest consumption of an *answered* query on the shipped tables
    and the seeded defects is below 1M (``benchmarks/bench_rlimit.py``
    measures it); the default leaves a margin of more than 10x.
``DEFAULT_GEOMETRY_RLIMIT``
    The same for one geometry (Eq. 1 / Eq. 5) query.
``SEARCH_BUDGET``
    Simulations of ``baliza verify``'s closed-loop search.
``CERTIFY_CELLS``
    Cells of 2.5 mm of ``baliza verify``'s coarse closed-loop certificate.
``DEFAULT_BACKSTOP``
    Wall-clock backstop of one query [s]: only there so that a query that burns
    time without counting resources cannot hang a run. An answer cut by it is
    ``unknown`` with a reason saying that it is machine-dependent.
"""

from __future__ import annotations

DEFAULT_RLIMIT = 10_000_000
DEFAULT_GEOMETRY_RLIMIT = 10_000_000
DEFAULT_BACKSTOP = 60.0

#: Simulations of the closed-loop search of ``baliza verify`` (its search phase;
#: shrinking a counterexample may spend as many again).
SEARCH_BUDGET = 25

#: Cells of the coarse certificate of ``baliza verify`` (``--certify-cells``).
CERTIFY_CELLS = 4
