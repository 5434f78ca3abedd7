"""Engines that run a rule table: the reference ``transitions`` machine (and the batch kernel)."""

from .engine import ControllerError, StepResult, TableController

__all__ = ["ControllerError", "StepResult", "TableController"]
