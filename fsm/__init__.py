"""Engines that run a rule table: the reference ``transitions`` machine and the batch kernel.

Owns the reference engine (:mod:`.engine`, one synchronous tick per step on a
``transitions`` machine with callables only), the numpy batch kernel compiled from
the same expressions (:mod:`.batch` and its modules) and the diagrams
(:mod:`.diagram`). Imports ``baliza.rules`` only.
"""

from baliza.fsm.engine import ControllerError, StepResult, TableController

__all__ = ["ControllerError", "StepResult", "TableController"]
