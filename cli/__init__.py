"""baliza: a formal rule engine and verification suite for rule-based parking controllers.

The packages, and what each may import (checked by ``tests/test_layering.py``):

``baliza.rules``
    The table format and the expression language: loader, schema, model. Imports
    nothing else of baliza.
``baliza.fsm``
    Engines that run a table: the reference ``transitions`` machine and the numpy
    batch kernel. Imports ``baliza.rules``.
``baliza.sim``
    The world: bicycle model, sensors, obstacles, collisions, closed loop, plots. It
    knows no rule table (it drives any controller through a small protocol) and
    imports nothing else of baliza.
``baliza.verify``
    The judges: z3 checks of the table, geometry proofs, closed-loop search,
    sweeps, reports. Joins ``baliza.fsm`` and ``baliza.sim``.
``baliza.main``, ``baliza.commands``
    The ``baliza`` command line (``python -m baliza``), one module per command.

In the repository these live in the folders ``cli/`` (this package), ``rules/``,
``fsm/``, ``sim/`` and ``verify/``; ``pyproject.toml`` maps them to the names above.
"""

__version__ = "0.1.0"
