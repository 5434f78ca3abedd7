"""Engines that run a rule table: the reference ``transitions`` machine (and the batch kernel)."""

from baliza.fsm.engine import ControllerError, StepResult, TableController

__all__ = ["ControllerError", "StepResult", "TableController"]
