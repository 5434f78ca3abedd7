"""The batch kernel: a rule table compiled to numpy, one lane per vehicle.

The kernel runs the same parsed expressions as the reference engine
(:mod:`fsm.engine`), compiled by :func:`rules.evaluate.compile_numpy`; no rule
is written a second time. Semantics are those of the reference, lane by lane
(one synchronous step per controller tick):

1. Readings that are NaN or outside their declared range are *no reading*;
   a transition whose guard or assignments read such an input is not enabled
   in that lane.
2. The transitions leaving the lane's current state are tried in file order;
   the first enabled one whose guard is true fires (at most one per tick).
   Lanes in a final state do not step any more.
3. The assignments of the fired transition run in the order written, each
   seeing the registers assigned before it.
4. The outputs are those of the lane's state after the step, evaluated with
   the new registers.

Partial operations: where the scalar backend raises (division by zero,
``sqrt`` of a negative number, ``asin``/``acos`` outside [-1, 1], ``**``
overflowing, ``tan`` of infinity) the numpy backend gives NaN. The kernel
recomputes, for every expression that contains such an operation, *whether
the scalar evaluation would have raised*, honouring the short-circuits of
``and``/``or`` and the branch choice of ``a if c else b`` exactly as
:func:`rules.evaluate.compile_scalar` evaluates them. Such a lane ends in
:data:`ERROR` (the closed loop reports ``controller_error``), as does an
assignment that would make a register non-finite, an output that reads an
input without a reading, and a non-finite output. On an error the lane keeps
the state it had before the tick (the state the reference closed loop
reports) and the tick's transition is not recorded.

Known, deliberate difference: arithmetic that overflows to infinity without
a partial operation (``1e300 * 1e300``) is not an error in the scalar
backend until it reaches a register or an output; the kernel agrees for
registers and outputs but may call a *guard* operand that is infinite an
error. With the declared input and register ranges this cannot happen.

Modules: this module (the public names, :class:`KernelController`) re-exports
:mod:`fsm.batch_kernel` (:class:`BatchKernel`), :mod:`fsm.batch_state`
(:class:`BatchState`, :class:`StepOutput`, the status codes) and
:mod:`fsm.batch_partial` (:func:`compile_failure`, :func:`fold_constants`).

Example
-------
>>> import numpy as np
>>> from baliza.rules import load
>>> k = BatchKernel(load("paper"))
>>> st = k.init(3)
>>> r = {n: np.array([100.0, 350.0, np.nan]) for n in ("SF1", "SF2", "SF3", "SR1", "SR2", "SR3")}
>>> r.update(heading=np.zeros(3), odometer=np.zeros(3))
>>> out = k.step(st, r)
>>> [k.state_names[i] for i in st.state], out.speed.tolist()
(['SEARCH', 'MEASURE', 'SEARCH'], [100.0, 100.0, 100.0])
>>> [k.transition_ids[c] for c in out.fired if c >= 0]
['S1.gap-start']
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from baliza.fsm.batch_kernel import BatchKernel
from baliza.fsm.batch_partial import Env, can_fail, compile_failure, fold_constants
from baliza.fsm.batch_state import (
    ERROR,
    FINAL,
    NONE,
    RUNNING,
    BatchState,
    BoolArray,
    FloatArray,
    IntArray,
    StepOutput,
)
from baliza.rules.model import Table

# isort: split
# The private helpers of the batch modules, re-exported: they were importable from
# here before the module was split.
from baliza.fsm.batch_kernel import _CState as _CState
from baliza.fsm.batch_kernel import _CTransition as _CTransition
from baliza.fsm.batch_kernel import _mask as _mask
from baliza.fsm.batch_partial import _PARTIAL_FUNCS as _PARTIAL_FUNCS
from baliza.fsm.batch_partial import _false as _false
from baliza.fsm.batch_partial import _truthy as _truthy

__all__ = [
    "ERROR", "FINAL", "NONE", "RUNNING", "BatchKernel", "BatchState", "BoolArray", "Env",
    "FloatArray", "IntArray", "KernelController", "StepOutput", "can_fail", "compile_failure",
    "fold_constants", "run_kernel", "visited_states",
]


def run_kernel(
    table: Table, readings: Sequence[Mapping[str, FloatArray]]
) -> tuple[BatchKernel, BatchState, list[StepOutput]]:
    """Step a fresh batch through a sequence of per-tick readings (open loop).

    Parameters
    ----------
    table : Table
    readings : sequence of mapping
        One mapping per tick, name -> array of one value per lane.

    Returns
    -------
    kernel, state, outputs
        The compiled kernel, the final :class:`BatchState` (``record()`` gives
        the fired transitions per lane) and every tick's :class:`StepOutput`.
    """
    kernel = BatchKernel(table)
    if not readings:
        return kernel, kernel.init(0), []
    n = int(np.asarray(next(iter(readings[0].values()))).shape[0])
    bs = kernel.init(n)
    outs = [kernel.step(bs, r) for r in readings]
    return kernel, bs, outs


def visited_states(kernel: BatchKernel, record: Sequence[tuple[int, int]]) -> tuple[str, ...]:
    """States in the order visited (repeats collapsed), from a lane's fired transitions."""
    states = [kernel.state_names[kernel.initial]]
    for _, code in record:
        target = kernel.table.transitions[code].target
        if states[-1] != target:
            states.append(target)
    return tuple(states)


class KernelController:
    """A :class:`BatchKernel` as a batch controller for :func:`sim.batch.run_batch`.

    Parameters
    ----------
    table : Table

    Attributes
    ----------
    kernel : BatchKernel
    batch : BatchState
        The running lanes (compacted by :meth:`take`); its ``events`` keep the
        fired transitions of all lanes, by original lane id.
    """

    def __init__(self, table: Table) -> None:
        self.kernel = BatchKernel(table)
        self.batch = self.kernel.init(0)
        names: set[str] = set()
        for tr in table.transitions:
            names |= tr.guard.names()
            for a in tr.assignments:
                names |= a.expr.names()
        for s in table.states:
            for ex in s.outputs.values():
                names |= ex.names()
        #: inputs the table reads anywhere (the closed loop casts only these beams)
        self.reads = frozenset(names & set(self.kernel.input_names))

    @property
    def state_names(self) -> tuple[str, ...]:
        """State names, indexed by state code."""
        return self.kernel.state_names

    def reset(self, n: int) -> None:
        """Start ``n`` lanes (ids ``0 .. n-1``) in the initial state."""
        self.batch = self.kernel.init(n)

    @property
    def states(self) -> IntArray:
        """State code of every running lane."""
        return self.batch.state

    @property
    def finished(self) -> BoolArray:
        """Lanes in a final state."""
        return np.asarray(self.batch.status == FINAL, dtype=bool)

    def step(self, readings: Mapping[str, Any], t: float = 0.0) -> StepOutput:
        """One tick (``t`` [s] is not used by the table semantics)."""
        return self.kernel.step(self.batch, readings)

    def take(self, idx: IntArray) -> None:
        """Keep only the lanes ``idx``."""
        self.batch = self.batch.take(idx)

    def record(self) -> dict[int, list[tuple[int, int]]]:
        """Fired transitions per original lane: ``lane -> [(tick, code), ...]``."""
        return self.batch.record()
