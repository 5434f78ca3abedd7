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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.rules.evaluate import compile_numpy
from baliza.rules.expr import Binary, BoolLit, BoolOp, Call, Compare, Cond, Expr, Name, Num, Unary
from baliza.rules.model import OUTPUTS, Table

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Env = Mapping[str, Any]

#: Lane status codes.
RUNNING, FINAL, ERROR = 0, 1, 2

#: Fired-transition code of a tick without a transition.
NONE = -1

_PARTIAL_FUNCS = frozenset({"sqrt", "asin", "acos", "tan"})


# ----------------------------------------------------------------- partiality
def can_fail(e: Expr) -> bool:
    """Whether ``e`` contains an operation the scalar backend may raise on."""
    for n in e.walk():
        if isinstance(n, Binary) and n.op in ("/", "**"):
            return True
        if isinstance(n, Call) and n.func in _PARTIAL_FUNCS:
            return True
    return False


def _false(env: Env) -> Any:
    return False


def _truthy(v: Any) -> Any:
    return np.asarray(v, dtype=bool)


def compile_failure(e: Expr) -> Callable[[Env], Any]:
    """Compile ``e`` to ``f(env) -> mask``: where :func:`~rules.evaluate.compile_scalar` raises.

    The mask is True in the lanes in which the scalar evaluation of ``e`` on
    the same values would raise :class:`~rules.evaluate.EvalError` (a
    partial operation), following the scalar evaluation order: ``and``/``or``
    stop at the first deciding operand and a conditional evaluates one
    branch. Values of sub-expressions come from
    :func:`rules.evaluate.compile_numpy` (partial results are NaN there).
    Inputs are assumed finite (the kernel never evaluates a guard that reads
    an input without a reading).
    """
    if not can_fail(e):
        return _false
    if isinstance(e, (Num, BoolLit, Name)):
        return _false
    if isinstance(e, Unary):
        return compile_failure(e.operand)
    if isinstance(e, Binary):
        fl, fr = compile_failure(e.left), compile_failure(e.right)
        if e.op == "/":
            rv = compile_numpy(e.right)

            def div(env: Env) -> Any:
                return fl(env) | fr(env) | (np.asarray(rv(env), dtype=float) == 0.0)

            return div
        if e.op == "**":
            lv, rvv, whole = compile_numpy(e.left), compile_numpy(e.right), compile_numpy(e)

            def power(env: Env) -> Any:
                ok_in = np.isfinite(lv(env)) & np.isfinite(rvv(env))
                return fl(env) | fr(env) | (ok_in & ~np.isfinite(whole(env)))

            return power
        return lambda env: fl(env) | fr(env)
    if isinstance(e, Compare):
        fl, fr = compile_failure(e.left), compile_failure(e.right)
        return lambda env: fl(env) | fr(env)
    if isinstance(e, BoolOp):
        parts = tuple((compile_failure(v), compile_numpy(v)) for v in e.values)
        is_and = e.op == "and"

        def boolop(env: Env) -> Any:
            failed: Any = False
            alive: Any = True  # the scalar evaluation reaches this operand
            for fail, value in parts:
                failed = failed | (alive & fail(env))
                t = _truthy(value(env))
                alive = alive & (t if is_and else ~t)
            return failed

        return boolop
    if isinstance(e, Call):
        fargs = tuple(compile_failure(a) for a in e.args)
        whole = compile_numpy(e)
        vals = tuple(compile_numpy(a) for a in e.args)
        partial = e.func in _PARTIAL_FUNCS

        def call(env: Env) -> Any:
            failed: Any = False
            for f in fargs:
                failed = failed | f(env)
            if partial:
                ok_in: Any = True
                for v in vals:
                    ok_in = ok_in & ~np.isnan(v(env))
                failed = failed | (ok_in & np.isnan(whole(env)))
            return failed

        return call
    if isinstance(e, Cond):
        ft, fb, fo = (compile_failure(x) for x in (e.test, e.body, e.orelse))
        tv = compile_numpy(e.test)

        def cond(env: Env) -> Any:
            t = _truthy(tv(env))
            return ft(env) | (t & fb(env)) | (~t & fo(env))

        return cond
    raise TypeError(f"unknown expression node {type(e).__name__}")


def fold_constants(e: Expr, constants: Mapping[str, float]) -> Expr:
    """``e`` with every sub-expression that reads only constants replaced by its value.

    Only sub-expressions whose evaluation does not fail are folded, and their
    value is computed by :func:`rules.evaluate.compile_numpy` on the same
    scalars the kernel would pass every tick, so the folded expression gives
    bit-identical results (and the same failures, see :func:`compile_failure`).
    """
    if isinstance(e, (Num, BoolLit)):
        return e
    if isinstance(e, Name):
        if e.kind != "const" and e.id in constants and e.kind not in ("input", "register"):
            return Num(e.loc, float(constants[e.id]))
        return e
    if isinstance(e, Unary):
        new: Expr = replace(e, operand=fold_constants(e.operand, constants))
    elif isinstance(e, (Binary, Compare)):
        new = replace(e, left=fold_constants(e.left, constants),
                      right=fold_constants(e.right, constants))
    elif isinstance(e, BoolOp):
        new = replace(e, values=tuple(fold_constants(v, constants) for v in e.values))
    elif isinstance(e, Call):
        new = replace(e, args=tuple(fold_constants(a, constants) for a in e.args))
    elif isinstance(e, Cond):
        new = replace(e, test=fold_constants(e.test, constants),
                      body=fold_constants(e.body, constants),
                      orelse=fold_constants(e.orelse, constants))
    else:
        raise TypeError(f"unknown expression node {type(e).__name__}")
    if any(not (isinstance(n, (Num, BoolLit)) or (isinstance(n, Name) and n.kind == "const"))
           for n in new.walk() if not n.children()):
        return new
    if isinstance(new, (BoolOp, Cond)):
        return new  # keep the boolean structure (no speed to gain)
    with np.errstate(all="ignore"):
        if bool(compile_failure(new)({})):
            return new  # the failure is the kernel's to report
        val = compile_numpy(new)({})
    if new.type == "bool":
        return BoolLit(e.loc, bool(val))
    return Num(e.loc, float(val))


# ------------------------------------------------------------------- compiled
@dataclass(frozen=True)
class _CTransition:
    code: int
    tid: str
    target: int
    guard: Callable[[Env], Any]
    guard_fails: Callable[[Env], Any]
    assigns: tuple[tuple[str, Callable[[Env], Any], Callable[[Env], Any]], ...]
    reads: tuple[int, ...]  # indices of the inputs read (guard and assignments)
    may_fail: bool = True  # the guard contains a partial operation


@dataclass(frozen=True)
class _CState:
    index: int
    name: str
    final: bool
    outgoing: tuple[_CTransition, ...]
    outputs: tuple[tuple[str, Callable[[Env], Any], Callable[[Env], Any], tuple[int, ...]], ...]
    names_in: frozenset[str]  # names the state's transitions read
    names_out: frozenset[str]  # names the state's outputs read


@dataclass
class BatchState:
    """Per-lane state of the kernel (mutable; arrays of length ``n``).

    Attributes
    ----------
    lane : ndarray of int
        Original lane ids (kept through :meth:`take`).
    state : ndarray of int
        Index into :attr:`BatchKernel.state_names` of each lane's state.
    registers : dict of str to ndarray
        Register values [register units].
    status : ndarray of int
        :data:`RUNNING`, :data:`FINAL` or :data:`ERROR`.
    error : ndarray of int
        Index into :attr:`BatchKernel.elements` of what failed (``-1``: nothing).
    tick : int
        Ticks stepped so far (the same for all lanes).
    events : list of tuple of ndarray
        ``(lane, tick, code)`` of every fired transition, appended per tick.
    cache, cached : ndarray
        Last values ``(2, n)`` of the outputs that are not constants and
        read no input (see :meth:`BatchKernel.step`), and whether they are
        those of the lane's current state and registers.
    """

    lane: IntArray
    state: IntArray
    registers: dict[str, FloatArray]
    status: IntArray
    error: IntArray
    tick: int = 0
    events: list[tuple[IntArray, IntArray, IntArray]] = field(default_factory=list)
    cache: FloatArray = field(default_factory=lambda: np.zeros((len(OUTPUTS), 0)))
    cached: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __post_init__(self) -> None:
        n = self.lane.shape[0]
        if self.cache.shape != (len(OUTPUTS), n):
            self.cache = np.full((len(OUTPUTS), n), np.nan)
            self.cached = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        """Number of lanes."""
        return int(self.lane.shape[0])

    def take(self, idx: IntArray) -> BatchState:
        """The lanes ``idx`` (a compaction); events are shared, not filtered."""
        return BatchState(self.lane[idx], self.state[idx],
                          {k: v[idx] for k, v in self.registers.items()},
                          self.status[idx], self.error[idx], self.tick, self.events,
                          self.cache[:, idx], self.cached[idx])

    def record(self) -> dict[int, list[tuple[int, int]]]:
        """Fired transitions per original lane: ``lane -> [(tick, code), ...]`` in order."""
        out: dict[int, list[tuple[int, int]]] = {}
        if not self.events:
            return out
        lanes = np.concatenate([e[0] for e in self.events])
        ticks = np.concatenate([e[1] for e in self.events])
        codes = np.concatenate([e[2] for e in self.events])
        order = np.lexsort((ticks, lanes))
        for i in order:
            out.setdefault(int(lanes[i]), []).append((int(ticks[i]), int(codes[i])))
        return out


@dataclass(frozen=True)
class StepOutput:
    """What one batch tick did, per lane.

    Attributes
    ----------
    speed, steer : ndarray
        Commanded outputs [mm/s], [rad] (NaN in lanes that failed).
    fired : ndarray of int
        Code of the transition fired (index into
        :attr:`BatchKernel.transition_ids`), :data:`NONE` for none.
    failed : ndarray of bool
        Lanes that ended in :data:`ERROR` on this tick.
    nonfinite : ndarray of bool
        Of those, lanes whose outputs evaluated without a partial operation
        but to a non-finite number (the reference closed loop reports the new
        state for these).
    """

    speed: FloatArray
    steer: FloatArray
    fired: IntArray
    failed: BoolArray
    nonfinite: BoolArray


class BatchKernel:
    """A :class:`~rules.model.Table` compiled to masks and arrays.

    Parameters
    ----------
    table : Table

    Attributes
    ----------
    state_names : tuple of str
        State names; a lane's state is an index into this tuple.
    transition_ids : tuple of str
        Transition ids in file order; fired-transition codes index this.
    input_names : tuple of str
        Declared inputs, in declaration order.
    elements : tuple of str
        What may fail (``transition S2.stop set R``, ``state ARC1 steer``);
        :attr:`BatchState.error` indexes this.
    """

    def __init__(self, table: Table) -> None:
        self.table = table
        self.constants: dict[str, float] = dict(table.constants)
        self.state_names = tuple(s.name for s in table.states)
        self.transition_ids = tuple(t.id for t in table.transitions)
        self.input_names = tuple(i.name for i in table.inputs)
        self._domains = tuple((i.lo, i.hi) for i in table.inputs)
        in_index = {n: k for k, n in enumerate(self.input_names)}
        sindex = {n: k for k, n in enumerate(self.state_names)}
        elements: list[str] = []

        def element(text: str) -> int:
            elements.append(text)
            return len(elements) - 1

        self._el_guard: dict[int, int] = {}
        self._el_set: dict[tuple[int, str], int] = {}
        self._el_out: dict[tuple[int, str], int] = {}
        compiled_tr: dict[str, _CTransition] = {}
        for code, tr in enumerate(table.transitions):
            reads = tr.guard.names() | {n for a in tr.assignments for n in a.expr.names()}
            guard = fold_constants(tr.guard, self.constants)
            compiled_tr[tr.id] = _CTransition(
                code, tr.id, sindex[tr.target], compile_numpy(guard),
                compile_failure(guard),
                tuple((a.register, compile_numpy(fold_constants(a.expr, self.constants)),
                       compile_failure(fold_constants(a.expr, self.constants)))
                      for a in tr.assignments),
                tuple(sorted(in_index[n] for n in reads if n in in_index)),
                can_fail(guard),
            )
            self._el_guard[code] = element(f"transition {tr.id} guard")
            for a in tr.assignments:
                self._el_set[(code, a.register)] = element(f"transition {tr.id} set {a.register}")
        states: list[_CState] = []
        for s in table.states:
            out = []
            for o in OUTPUTS:
                ex = s.outputs[o]
                self._el_out[(sindex[s.name], o)] = element(f"state {s.name} {o}")
                fx = fold_constants(ex, self.constants)
                out.append((o, compile_numpy(fx), compile_failure(fx),
                            tuple(sorted(in_index[n] for n in ex.names() if n in in_index))))
            outgoing = tuple(compiled_tr[t.id] for t in table.outgoing(s.name))
            names_in: set[str] = set()
            for t in table.outgoing(s.name):
                names_in |= t.guard.names() | {n for a in t.assignments for n in a.expr.names()}
            names_out: set[str] = set()
            for o in OUTPUTS:
                names_out |= s.outputs[o].names()
            states.append(_CState(sindex[s.name], s.name, s.final, outgoing, tuple(out),
                                  frozenset(names_in), frozenset(names_out)))
        self._states = tuple(states)
        self.elements = tuple(elements)
        self.initial = sindex[table.initial.name]
        self.finals = frozenset(k for k, s in enumerate(states) if s.final)
        self._final_mask = np.array([s.final for s in states], dtype=bool)
        self._reg_init = {r.name: float(r.init) for r in table.registers}
        # outputs that read only constants are evaluated once: a lookup by state
        n_s = len(states)
        self._const_out = (np.full(n_s, np.nan), np.full(n_s, np.nan))
        self._const_fail = (np.zeros(n_s, dtype=bool), np.zeros(n_s, dtype=bool))
        self._dynamic: set[int] = set()
        self._dynamic_out: set[tuple[int, str]] = set()
        for s in table.states:
            k = sindex[s.name]
            for j, o in enumerate(OUTPUTS):
                ex = s.outputs[o]
                if ex.names() <= set(self.constants):
                    with np.errstate(all="ignore"):
                        self._const_fail[j][k] = bool(compile_failure(ex)(self.constants))
                        val = float(np.asarray(compile_numpy(ex)(self.constants), dtype=float))
                    if self._const_fail[j][k]:
                        val = np.nan
                    self._const_out[j][k] = val
                    if not np.isfinite(val) and not self._const_fail[j][k]:
                        self._dynamic.add(k)  # evaluated per lane: non-finite output
                        self._dynamic_out.add((k, o))
                else:
                    self._dynamic.add(k)
                    self._dynamic_out.add((k, o))
        self._const_bad = self._const_fail[0] | self._const_fail[1]
        self._any_const_bad = bool(self._const_bad.any())
        #: dynamic outputs, per state: any, per output, and whether they read inputs
        self._dynamic_order = tuple(sorted(self._dynamic))
        self._dyn_state = np.array([k in self._dynamic for k in range(n_s)], dtype=bool)
        self._dyn_out_state = tuple(
            np.array([(k, o) in self._dynamic_out for k in range(n_s)], dtype=bool)
            for o in OUTPUTS)
        self._dyn_outputs_any = tuple((j, o) for j, o in enumerate(OUTPUTS)
                                      if self._dyn_out_state[j].any())
        self._dyn_inputs = np.array(
            [any((k, o) in self._dynamic_out and rd for o, _, _, rd in states[k].outputs)
             for k in range(n_s)], dtype=bool)
        self._any_dyn_inputs = bool(self._dyn_inputs.any())
        read: set[int] = set()
        for ct in compiled_tr.values():
            read |= set(ct.reads)
        for cs in self._states:
            for *_, rd in cs.outputs:
                read |= set(rd)
        #: indices of the inputs the table reads anywhere (only those are range-checked)
        self._read_inputs = tuple(sorted(read))
        self._read_lo = np.array([[self._domains[r][0]] for r in self._read_inputs], dtype=float)
        self._read_hi = np.array([[self._domains[r][1]] for r in self._read_inputs], dtype=float)

    # ------------------------------------------------------------------ api
    def init(self, n: int, lanes: IntArray | None = None) -> BatchState:
        """``n`` lanes in the initial state with the initial registers."""
        lane = np.arange(n, dtype=np.int64) if lanes is None else np.asarray(lanes, np.int64)
        return BatchState(
            lane,
            np.full(n, self.initial, dtype=np.int64),
            {k: np.full(n, v) for k, v in self._reg_init.items()},
            np.where(self._final_mask[self.initial], FINAL, RUNNING) * np.ones(n, np.int64),
            np.full(n, -1, dtype=np.int64),
        )

    def is_final(self, state: IntArray) -> BoolArray:
        """Whether each state index is a final state."""
        return np.asarray(self._final_mask[state], dtype=bool)

    def state_of(self, bs: BatchState, i: int) -> str:
        """Name of lane ``i``'s state."""
        return self.state_names[int(bs.state[i])]

    def step(self, bs: BatchState, readings: Mapping[str, Any]) -> StepOutput:
        """One tick of every running lane of ``bs`` (updated in place).

        Parameters
        ----------
        bs : BatchState
            Lanes to step; lanes in final states and failed lanes do not move.
        readings : mapping of str to ndarray
            A value per lane for every declared input ([mm], [rad]); NaN means
            no reading.

        Returns
        -------
        StepOutput
        """
        n = bs.n
        inputs: dict[str, FloatArray] = {}
        for name in self.input_names:
            if name not in readings:
                raise ValueError(f"missing input '{name}' (table {self.table.id})")
            v = readings[name]
            if not (type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (n,)):
                v = np.asarray(v, dtype=float)
                if v.shape != (n,):
                    v = np.broadcast_to(v, (n,)).astype(float)
            inputs[name] = v
        running = bs.status == RUNNING
        source = bs.state.copy()
        fired = np.full(n, NONE, dtype=np.int64)
        failed = np.zeros(n, dtype=bool)
        regs = bs.registers
        with np.errstate(all="ignore"):
            # no reading: NaN or outside the declared range (only the inputs the table reads)
            avail: dict[int, BoolArray] = {}  # a reading (not missing), per input read
            if self._read_inputs:
                vals = np.stack([inputs[self.input_names[r]] for r in self._read_inputs])
                ok_in = vals >= self._read_lo
                ok_in &= vals <= self._read_hi
                for j, r in enumerate(self._read_inputs):
                    avail[r] = ok_in[j]
            avail_of: dict[tuple[int, ...], BoolArray | None] = {}
            all_running = bool(running.all())
            # every lane's values at once (guards are evaluated on all lanes, masked by state)
            env: dict[str, Any] = dict(self.constants)
            env.update(inputs)
            env.update(regs)
            # -- transitions, per occupied state --------------------------------
            occupied = np.bincount(source if all_running else source[running],
                                   minlength=len(self._states))
            for cs in self._states:
                if not cs.outgoing or occupied[cs.index] == 0:
                    continue
                pending = source == cs.index
                if not all_running:
                    pending &= running
                for ct in cs.outgoing:
                    av = avail_of.get(ct.reads, False)
                    if av is False:
                        av = None
                        for r in ct.reads:
                            av = avail[r] if av is None else (av & avail[r])
                        avail_of[ct.reads] = av
                    enabled = pending if av is None else pending & av
                    if ct.may_fail:
                        bad = enabled & _mask(ct.guard_fails(env), n)
                        true = enabled & ~bad & _mask(ct.guard(env), n)
                        if bad.any():
                            sel_bad = np.flatnonzero(bad)
                            failed[sel_bad] = True
                            bs.error[sel_bad] = self._el_guard[ct.code]
                            pending = pending & ~bad
                    else:
                        true = enabled & _mask(ct.guard(env), n)
                    if true.any():
                        sel = np.flatnonzero(true)
                        ok = self._assign(bs, ct, sel, inputs, failed)
                        sel = sel[ok]
                        fired[sel] = ct.code
                        bs.state[sel] = ct.target
                        bs.cached[sel] = False
                        pending = pending & ~true
                        if not pending.any():
                            break
            # -- outputs of the state after the step ------------------------------
            live = ~failed & (bs.status != ERROR)
            st = bs.state
            speed = self._const_out[0][st]
            steer = self._const_out[1][st]
            out_arr = {"speed": speed, "steer": steer}
            nonfinite = np.zeros(n, dtype=bool)
            if self._any_const_bad and (self._const_bad[st] & live).any():
                for j, oname in enumerate(OUTPUTS):
                    sel = np.flatnonzero(live & self._const_fail[j][st] & ~failed)
                    failed[sel] = True
                    for i in sel:
                        bs.error[i] = self._el_out[(int(st[i]), oname)]
            if self._dynamic:
                self._dynamic_outputs(bs, st, live, fired, failed, nonfinite, out_arr,
                                      inputs, avail)
        # a failed lane keeps its pre-tick state (what the closed loop reports),
        # except for a non-finite output, which the loop sees after the step
        if failed.any():
            revert = failed & ~nonfinite
            bs.state[revert] = source[revert]
            fired[revert] = NONE
            bs.status[failed] = ERROR
            speed[failed] = np.nan
            steer[failed] = np.nan
        done = self._final_mask[bs.state]
        done &= bs.status == RUNNING
        bs.status[done] = FINAL
        rec = np.flatnonzero(fired != NONE)
        if rec.size:
            bs.events.append((bs.lane[rec], np.full(rec.size, bs.tick, dtype=np.int64),
                              fired[rec]))
        bs.tick += 1
        return StepOutput(speed, steer, fired, failed, nonfinite)

    # ------------------------------------------------------------- helpers
    def _dynamic_outputs(self, bs: BatchState, st: IntArray, live: BoolArray, fired: IntArray,
                         failed: BoolArray, nonfinite: BoolArray,
                         out_arr: dict[str, FloatArray], inputs: Mapping[str, FloatArray],
                         avail: Mapping[int, BoolArray]) -> None:
        """Outputs that are not constants, in the lanes whose state has such outputs.

        An output that reads no input depends only on the lane's state and
        registers, which change only when the lane fires a transition: it is
        evaluated then (or when not cached yet) and kept in ``bs.cache``
        between (same value, same failure verdict as evaluating it every
        tick). Outputs that read inputs are evaluated every tick.
        """
        in_dyn = self._dyn_state[st]
        in_dyn &= live
        if not in_dyn.any():
            return
        need = in_dyn > bs.cached  # in_dyn and not cached (a fired lane is not cached)
        if self._any_dyn_inputs:
            need |= in_dyn & self._dyn_inputs[st]
        if need.any():
            idx = np.flatnonzero(need)
            st_idx = st[idx]
            for k in self._dynamic_order:
                sub = idx[st_idx == k] if len(self._dynamic_order) > 1 else idx
                if sub.size == 0:
                    continue
                cs = self._states[k]
                env = self._env(cs.names_out, sub, inputs, bs.registers)
                for j, (oname, fn, fails, reads) in enumerate(cs.outputs):
                    if (k, oname) not in self._dynamic_out:
                        continue
                    bad = np.array(_mask(fails(env), sub.size))
                    for r in reads:
                        bad |= ~avail[r][sub]
                    val = np.broadcast_to(np.asarray(fn(env), dtype=float), (sub.size,))
                    bs.cache[j, sub] = val
                    if bad.any():
                        sel = sub[bad]
                        new_fail = sel[~failed[sel]]
                        failed[new_fail] = True
                        bs.error[new_fail] = self._el_out[(k, oname)]
                    nf = ~bad & ~np.isfinite(val)
                    if nf.any():
                        sel = sub[nf]
                        sel = sel[~failed[sel]]
                        failed[sel] = True
                        nonfinite[sel] = True
                        bs.error[sel] = self._el_out[(k, oname)]
            bs.cached[idx] = True
        for j, oname in self._dyn_outputs_any:
            where = self._dyn_out_state[j][st]
            where &= in_dyn
            np.copyto(out_arr[oname], bs.cache[j], where=where)

    def _env(self, names: frozenset[str], idx: IntArray | None,
             inputs: Mapping[str, FloatArray], regs: Mapping[str, FloatArray]) -> dict[str, Any]:
        env: dict[str, Any] = {}
        for name in names:
            if name in inputs:
                env[name] = inputs[name] if idx is None else inputs[name][idx]
            elif name in regs:
                env[name] = regs[name] if idx is None else regs[name][idx]
            else:
                env[name] = self.constants[name]
        return env

    def _assign(self, bs: BatchState, ct: _CTransition, sel: IntArray,
                inputs: Mapping[str, FloatArray], failed: BoolArray) -> BoolArray:
        """Run ``ct``'s assignments in lanes ``sel``; returns the lanes that did not fail."""
        env: dict[str, Any] = dict(self.constants)
        for k, v in inputs.items():
            env[k] = v[sel]
        for k, v in bs.registers.items():
            env[k] = v[sel].copy()
        ok = np.ones(sel.size, dtype=bool)
        for reg, fn, fails in ct.assigns:
            bad = _mask(fails(env), sel.size)
            val = np.broadcast_to(np.asarray(fn(env), dtype=float), (sel.size,)).copy()
            bad = bad | ~np.isfinite(val)
            newly = ok & bad
            if newly.any():
                bs.error[sel[newly]] = self._el_set[(ct.code, reg)]
            ok &= ~bad
            env[reg] = val
        for reg, _, _ in ct.assigns:
            bs.registers[reg][sel[ok]] = env[reg][ok]
        failed[sel[~ok]] = True
        return ok


def _mask(v: Any, n: int) -> BoolArray:
    """A boolean array of length ``n`` from a scalar or array result."""
    a = np.asarray(v, dtype=bool)
    if a.shape != (n,):
        a = np.broadcast_to(a, (n,))
    return a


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
