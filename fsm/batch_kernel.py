"""The batch kernel proper: a rule table compiled to masks and arrays (see :mod:`fsm.batch`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.fsm.batch_partial import Env, can_fail, compile_failure, fold_constants
from baliza.fsm.batch_state import ERROR, FINAL, NONE, RUNNING, BatchState, StepOutput
from baliza.rules.evaluate import compile_numpy
from baliza.rules.model import OUTPUTS, Table

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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
        self._el_guard: dict[int, int] = {}
        self._el_set: dict[tuple[int, str], int] = {}
        self._el_out: dict[tuple[int, str], int] = {}
        compiled_tr = self._compile_transitions(in_index, sindex, elements)
        states = self._compile_states(in_index, sindex, elements, compiled_tr)
        self._states = tuple(states)
        self.elements = tuple(elements)
        self.initial = sindex[table.initial.name]
        self.finals = frozenset(k for k, s in enumerate(states) if s.final)
        self._final_mask = np.array([s.final for s in states], dtype=bool)
        self._reg_init = {r.name: float(r.init) for r in table.registers}
        self._classify_outputs(sindex)
        self._range_checks(compiled_tr)

    # ------------------------------------------------------------- compilation
    def _compile_transitions(self, in_index: Mapping[str, int], sindex: Mapping[str, int],
                             elements: list[str]) -> dict[str, _CTransition]:
        """Compile every transition (guard, assignments, inputs read); appends their elements."""
        compiled_tr: dict[str, _CTransition] = {}
        for code, tr in enumerate(self.table.transitions):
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
            self._el_guard[code] = _element(elements, f"transition {tr.id} guard")
            for a in tr.assignments:
                self._el_set[(code, a.register)] = _element(
                    elements, f"transition {tr.id} set {a.register}")
        return compiled_tr

    def _compile_states(self, in_index: Mapping[str, int], sindex: Mapping[str, int],
                        elements: list[str],
                        compiled_tr: Mapping[str, _CTransition]) -> list[_CState]:
        """Compile every state (outputs, outgoing transitions); appends the outputs' elements."""
        table = self.table
        states: list[_CState] = []
        for s in table.states:
            out = []
            for o in OUTPUTS:
                ex = s.outputs[o]
                self._el_out[(sindex[s.name], o)] = _element(elements, f"state {s.name} {o}")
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
        return states

    def _classify_outputs(self, sindex: Mapping[str, int]) -> None:
        """Constant outputs become a lookup by state; the others are *dynamic* (per lane)."""
        table, states = self.table, self._states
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

    def _range_checks(self, compiled_tr: Mapping[str, _CTransition]) -> None:
        """The inputs the table reads anywhere and their declared ranges."""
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
        running = bs.status == RUNNING
        source = bs.state.copy()
        fired = np.full(n, NONE, dtype=np.int64)
        failed = np.zeros(n, dtype=bool)
        if any(name not in readings for name in self.input_names):
            # a declared input the sensors do not provide: the reference engine fails
            # the tick (ValueError, a controller error of the run), so does every lane
            failed[running] = True
            nan = np.full(n, np.nan)
            self._end_tick(bs, source, nan.copy(), nan.copy(), fired, failed,
                           np.zeros(n, dtype=bool))
            return StepOutput(nan.copy(), nan.copy(), fired, failed, np.zeros(n, dtype=bool))
        inputs = self._inputs(readings, n)
        with np.errstate(all="ignore"):
            avail = self._availability(inputs)
            self._fire(bs, inputs, avail, running, source, fired, failed)
            speed, steer, nonfinite = self._outputs(bs, inputs, avail, fired, failed)
        self._end_tick(bs, source, speed, steer, fired, failed, nonfinite)
        return StepOutput(speed, steer, fired, failed, nonfinite)

    # ------------------------------------------------------------- stages of a tick
    def _inputs(self, readings: Mapping[str, Any], n: int) -> dict[str, FloatArray]:
        """Every declared input as a float array of length ``n``."""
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
        return inputs

    def _availability(self, inputs: Mapping[str, FloatArray]) -> dict[int, BoolArray]:
        """Whether each input read has a reading (not NaN, inside its declared range)."""
        # no reading: NaN or outside the declared range (only the inputs the table reads)
        avail: dict[int, BoolArray] = {}  # a reading (not missing), per input read
        if self._read_inputs:
            vals = np.stack([inputs[self.input_names[r]] for r in self._read_inputs])
            ok_in = vals >= self._read_lo
            ok_in &= vals <= self._read_hi
            for j, r in enumerate(self._read_inputs):
                avail[r] = ok_in[j]
        return avail

    def _fire(self, bs: BatchState, inputs: Mapping[str, FloatArray],
              avail: Mapping[int, BoolArray], running: BoolArray, source: IntArray,
              fired: IntArray, failed: BoolArray) -> None:
        """Fire the first enabled transition with a true guard, per running lane.

        Updates ``bs`` (state, registers, errors), ``fired`` and ``failed`` in place.
        """
        n = bs.n
        regs = bs.registers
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

    def _outputs(self, bs: BatchState, inputs: Mapping[str, FloatArray],
                 avail: Mapping[int, BoolArray], fired: IntArray,
                 failed: BoolArray) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Outputs of each lane's state after the step: speed, steer and the non-finite mask.

        Lanes whose output fails are added to ``failed``.
        """
        n = bs.n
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
        return speed, steer, nonfinite

    def _end_tick(self, bs: BatchState, source: IntArray, speed: FloatArray,
                  steer: FloatArray, fired: IntArray, failed: BoolArray,
                  nonfinite: BoolArray) -> None:
        """Failed lanes to :data:`ERROR`, finished ones to :data:`FINAL`; record the firings."""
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



def _element(elements: list[str], text: str) -> int:
    """Append ``text`` to ``elements``; its index."""
    elements.append(text)
    return len(elements) - 1
