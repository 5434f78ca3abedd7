"""Tick-by-tick reachability of the closed loop over cells: the certificate's engine.

The rule table is run by its own parsed expressions (the interval backend,
:mod:`rules.interval`), tick by tick as :func:`sim.loop.run` runs it, on
*lanes*: each lane is a set of runs of one cell and one scan-phase index, held
as a box (pose, odometer, registers, held laser readings) together with a
controller state. Per simulator step:

1. the controller tick: the guards of the lane's state are evaluated three-valued
   in priority order; a guard that is *maybe* splits the lane into "fires at this
   tick" and "not yet" (each narrowed by the guard: a held laser reading that
   made the guard true stays so until the next scan); assignments and outputs
   are evaluated on the narrowed boxes; a lane entering a final state ends
   ``parked`` and its final pose is judged by the table's acceptance criteria;
2. the exact-arc step of the bicycle model on the box, the body swept over the
   step checked against every obstacle (:func:`geometry.may_touch`);
3. the odometer, the laser scan when the lane's phase says one is due
   (:func:`geometry.beam_range`), and the end of the road (``refused``).

Lanes of the same cell, phase and state are then joined (the hull of their
boxes), so the number of lanes stays bounded by cells x phases x states.

Every lane box holds every run it stands for, so what no lane reaches no run
reaches: a cell with no possible contact and no possible controller error is
proved free of both, for every (d, p) in it, every start in the start range and
every scan phase index. Anything else is only *possible*; the cell is split or
tried concretely (:mod:`verify.certify.cells`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baliza.rules import interval as iv
from baliza.rules.interval import Bool3, Interval, compile_interval, narrow_guard
from baliza.rules.model import METRICS, Table
from baliza.sim.protocol import BEAMS
from baliza.sim.sensors import BEAM_ANGLES, LidarModel, scanner_mounts
from baliza.sim.vehicle import VehicleParams
from baliza.verify.certify import geometry as geo

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

OBSTACLES = ("rear_car", "front_car", "kerb")


@dataclass(frozen=True)
class ReachConfig:
    """The closed loop the certificate is about (the defaults of ``baliza sim``).

    Attributes
    ----------
    dt : float
        Simulator step [s]; the controller ticks every step.
    t_max : float
        Simulated time limit [s].
    phases : tuple of int
        Scan-phase indices: the first laser scan at step m (t = m dt), then every
        ``scan_steps`` steps.
    kerb_gap, kerb_depth : float
        Paper layout [mm].
    max_lanes : int
        Lanes alive at once per cell of the batch, on average, beyond which the reach
        gives up on the cells with the most lanes (those cells then unknown), until
        the rest are within the bound: a bound on the batch's memory (a lane of
        ``paper`` is 53 columns, 305 bytes; 1000 lanes for each of 1500 cells is about
        0.5 GB).
    per_group : int
        Lanes kept per cell, scan phase and state after each tick: more are joined
        (hull, registers included) with the lanes of the nearest registers and pose
        (0: never).
    per_pose : int
        Lanes kept per cell, scan phase, state and set of live registers (those that
        differ in pose only: they entered the state at different ticks); more are
        joined with the lanes of the nearest pose (0: never).
    points : int
        Most lanes one firing lane is split into, one per value of the integer inputs
        its assignments read (a reading under a laser error of 10 mm takes about 20
        values; each lane then latches exact registers).
    slices : int
        At a scan, a lane on which a guard that reads a beam is undecided, or whose
        reading may jump (a beam at an obstacle's corner), is cut into this many lanes
        along x, so that a reading (and the guard it decides) is enclosed over a finer
        box.
    slice_jumps : bool
        Whether a lane whose reading may jump is sliced too (not only one on which a
        guard is undecided).
    contract : int
        At the tick after a scan, a lane on which a guard that reads a beam is
        undecided has its x box narrowed for each outcome (:meth:`_Reach.contract`):
        the box is cut into this many slices, each read again, and the slices on
        which the guard cannot take that outcome are dropped (0 or 1: never).
    laser_abs, laser_rel : float
        Bounded laser error: every reading of a true range ``r`` [mm] may be off by up
        to ``max(laser_abs, laser_rel * r)`` before the 1 mm rounding (the Hokuyo
        datasheet: 10 mm below 1 m, 1 % above, is ``laser_abs=10, laser_rel=0.01``).
    compass : float
        Bounded compass error per reading [rad].
    odometer_rel : float
        Bounded odometer scale error per step: the measured distance of a step ``ds``
        is ``ds (1 + k)`` with ``|k| <= odometer_rel``, so the odometer is off by up to
        ``odometer_rel`` times the path length driven.
    """

    dt: float = 0.02
    t_max: float = 120.0
    phases: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    kerb_gap: float = 50.0
    kerb_depth: float = 150.0
    max_lanes: int = 1000
    per_group: int = 48
    per_pose: int = 12
    points: int = 32
    slices: int = 6
    slice_jumps: bool = True
    contract: int = 8
    lidar: LidarModel = field(default_factory=LidarModel)
    laser_abs: float = 0.0
    laser_rel: float = 0.0
    compass: float = 0.0
    odometer_rel: float = 0.0

    @property
    def scan_steps(self) -> int:
        """Simulator steps per laser scan (the scan period must be a multiple of dt)."""
        period = 1.0 / float(self.lidar.scan_rate_hz or 1.0 / self.dt)
        n = round(period / self.dt)
        if n < 1 or abs(n * self.dt - period) > 1e-12:
            raise ValueError("the certificate needs a scan period that is a multiple of dt")
        return int(n)


@dataclass
class CellFacts:
    """What the reach found possible, per cell (arrays of length n_cells).

    ``may_*`` flags: some run of the cell may end so (or may err, may touch).
    ``metric_lo/hi``: the hull of the final metrics over the parked runs.
    ``crit_may_fail/pass``: some parked run may miss / may meet the criterion.
    ``stopped``: the reach stopped following the cell once both a parked and a refused
    run were possible (asked for by ``stop_mixed``: the cell is to be split anyway).
    The lanes of a cell where a contact, an error or an invariant failure became
    possible are dropped too: its verdict cannot be decided at this size, and what it
    may do later no longer matters (its ``contact`` lists the obstacles met so far).
    """

    n: int
    may_collide: BoolArray
    may_error: BoolArray
    may_parked: BoolArray
    may_refused: BoolArray
    may_timeout: BoolArray
    gave_up: BoolArray
    crit_may_fail: dict[str, BoolArray]
    crit_may_pass: dict[str, BoolArray]
    metric_lo: dict[str, FloatArray]
    metric_hi: dict[str, FloatArray]
    contact: dict[str, BoolArray]
    invariant: dict[str, BoolArray] = field(default_factory=dict)
    stopped: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    notes: list[str] = field(default_factory=list)
    #: every run of the cell errs (not only may): splitting it cannot help
    must_error: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @staticmethod
    def empty(n: int, criteria: list[str]) -> CellFacts:
        z = np.zeros(n, dtype=bool)
        return CellFacts(
            n, z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(),
            {c: z.copy() for c in criteria},
            {c: z.copy() for c in criteria},
            {m: np.full(n, np.inf) for m in METRICS},
            {m: np.full(n, -np.inf) for m in METRICS},
            {o: z.copy() for o in OBSTACLES},
            stopped=z.copy(), must_error=z.copy(),
        )


class _Lanes:
    """Columns of lane data: ints ``cell ph st`` and float/bool columns."""

    def __init__(self, cols: dict[str, NDArray[Any]]) -> None:
        self.cols = cols

    def __len__(self) -> int:
        return int(self.cols["cell"].shape[0])

    def take(self, idx: NDArray[Any]) -> _Lanes:
        return _Lanes({k: v[idx] for k, v in self.cols.items()})

    def view(self) -> _Lanes:
        """The same lanes without a copy of the columns: a new dict of the same arrays
        (columns are replaced, never written in place)."""
        return _Lanes(dict(self.cols))

    def pick(self, mask: BoolArray) -> _Lanes:
        """The lanes of ``mask``; all of them without a copy of the columns
        (:meth:`view`)."""
        if mask.all():
            return self.view()
        return self.take(np.flatnonzero(mask))

    def iv(self, name: str) -> Interval:
        return Interval(self.cols[name + "_lo"], self.cols[name + "_hi"])

    def set_iv(self, name: str, v: Interval) -> None:
        n = len(self)
        self.cols[name + "_lo"] = np.broadcast_to(np.asarray(v.lo, dtype=float), (n,)).copy()
        self.cols[name + "_hi"] = np.broadcast_to(np.asarray(v.hi, dtype=float), (n,)).copy()

    @staticmethod
    def concat(parts: list[_Lanes]) -> _Lanes:
        parts = [p for p in parts if len(p)]
        if not parts:
            raise ValueError("no lanes")
        if len(parts) == 1:
            return parts[0].view()
        keys = parts[0].cols.keys()
        return _Lanes({k: np.concatenate([p.cols[k] for p in parts]) for k in keys})

    def merge(self, per_group: int = 0, live: BoolArray | None = None,
              regs_order: list[str] | None = None, per_pose: int = 0) -> _Lanes:
        """Join lanes that hold runs of the same cell, phase and state where their hull
        loses (almost) nothing.

        Two lanes are joined when their live registers, y, heading and odometer
        distance boxes are equal and their x boxes touch: the hull is then their union
        (the slices of one lane along x, :meth:`_Reach.slice`, join again). Lanes that
        latched different values, or entered the state at different ticks (a different
        pose), stay apart. ``live`` (states x registers of ``regs_order``) says which
        registers a state may still read: the others do not keep lanes apart (their
        hull is kept, never read again).

        Two caps bound the lanes: with ``per_pose > 0``, the lanes of one (cell, phase,
        state) and one set of live registers are joined into at most ``per_pose``
        lanes; with ``per_group > 0``, the lanes of a (cell, phase, state) into at most
        ``per_group``. Each joined lane is the hull (registers included) of lanes
        adjacent in the order of their live registers, then of their pose (y first):
        the lanes that latched nearly the same values, or entered the state at nearby
        ticks, are joined first. Every join is a hull, so the lanes still hold every
        run.
        """
        c = self.cols
        st = c["st"]
        # one integer per (cell, phase, state), packed by the columns' own ranges
        n_ph, n_st = int(c["ph"].max()) + 1, int(st.max()) + 1
        key = (c["cell"].astype(np.int64) * n_ph + c["ph"]) * n_st + st
        if "dirty" in c:
            # only the groups a lane was added to since the last join need one: the
            # others were joined then and have only moved since (joining is never
            # needed for soundness, only for precision and the lanes' number)
            dirty = c["dirty"]
            in_dirty = np.isin(key, np.unique(key[dirty])) if dirty.any() else dirty
            c["dirty"] = np.zeros(len(self), dtype=bool)
            if not in_dirty.all():
                if not in_dirty.any():
                    return self
                joined = self.take(np.flatnonzero(in_dirty))
                del joined.cols["dirty"]
                joined = joined.merge(per_group, live, regs_order, per_pose)
                joined.cols["dirty"] = np.zeros(len(joined), dtype=bool)
                return _Lanes.concat([self.take(np.flatnonzero(~in_dirty)), joined])
            del c["dirty"]
            whole = self.merge(per_group, live, regs_order, per_pose)
            whole.cols["dirty"] = np.zeros(len(whole), dtype=bool)
            return whole
        names = regs_order if regs_order is not None else sorted(
            k[2:-3] for k in c if k.startswith("r_") and k.endswith("_lo"))
        regs: list[NDArray[Any]] = []
        for j, reg in enumerate(names):
            for side in ("_lo", "_hi"):
                col = c["r_" + reg + side]
                regs.append(col if live is None else np.where(live[st, j], col, 0.0))
        pose = [c[k] for k in ("y_lo", "y_hi", "phi_lo", "phi_hi", "s_lo", "s_hi")]
        order = np.lexsort([c["x_lo"], *pose[::-1], *regs[::-1], key])
        ks = key[order]
        new_key = np.r_[True, ks[1:] != ks[:-1]]
        new_regs = new_key.copy()
        for col in regs:
            cs = col[order]
            new_regs[1:] |= cs[1:] != cs[:-1]
        new = new_regs.copy()
        for col in pose:
            cs = col[order]
            new[1:] |= cs[1:] != cs[:-1]
        xl, xh = c["x_lo"][order], c["x_hi"][order]
        new[1:] |= xl[1:] > xh[:-1] + 1e-6
        starts = np.flatnonzero(new)
        if per_pose > 0:
            starts = _cap(starts, new_regs[starts], per_pose)
        if per_group > 0:
            starts = _cap(starts, new_key[starts], per_group)
        if starts.size == ks.size:
            return self
        out: dict[str, NDArray[Any]] = {}
        for k, v in c.items():
            vs = v[order]
            if k.endswith("_lo"):
                out[k] = np.minimum.reduceat(vs, starts)
            elif k.endswith("_hi"):
                out[k] = np.maximum.reduceat(vs, starts)
            elif v.dtype == bool:
                out[k] = np.logical_or.reduceat(vs, starts)
            else:
                out[k] = vs[starts]
        return _Lanes(out)


class _Compiled:
    """The table's expressions in the interval backend, compiled once."""

    def __init__(self, table: Table) -> None:
        self.table = table
        self.states = [s.name for s in table.states]
        self.code = {n: i for i, n in enumerate(self.states)}
        self.finals = {self.code[s.name] for s in table.states if s.final}
        self.regs = [r.name for r in table.registers]
        inputs = {i.name for i in table.inputs}
        #: inputs the simulator does not provide (it reads the six beams, the compass
        #: and the odometer): the engine fails on the first tick of every run
        self.unprovided = sorted(inputs - set(BEAMS) - {"heading", "odometer"})
        # an input outside its declared range is no reading for the engine
        self.domain = {i.name: (float(i.lo), float(i.hi)) for i in table.inputs}
        state_reads = {s.name: _state_reads(table, s.name) for s in table.states}
        read = set().union(*state_reads.values())
        self.beams = [b for b in BEAMS if b in read and b in inputs]
        self.trans: dict[int, list[tuple[Any, ...]]] = {}
        for s in table.states:
            lst = []
            for tr in table.outgoing(s.name):
                reads = tr.guard.names() | {n for a in tr.assignments for n in a.expr.names()}
                lst.append((tr, compile_interval(tr.guard),
                            [(a.register, compile_interval(a.expr)) for a in tr.assignments],
                            sorted(reads & set(self.beams)), self.code[tr.target]))
            self.trans[self.code[s.name]] = lst
        self.outputs = {self.code[s.name]: (compile_interval(s.outputs["speed"]),
                                            compile_interval(s.outputs["steer"]),
                                            s.outputs["speed"].names() | s.outputs["steer"].names())
                        for s in table.states}
        self.criteria = [(c.id, compile_interval(c.expr)) for c in table.acceptance]
        self.invariants = [(i.id, compile_interval(i.expr), i.expr.names() & set(self.beams),
                            None if i.states is None else [self.code[x] for x in i.states])
                           for i in table.invariants]
        # the beams a lane in each state reads
        self.use = np.array([[b in state_reads[name] for b in self.beams] for name in self.states],
                            dtype=bool).reshape(len(self.states), len(self.beams))
        # per state: does it read the compass / the odometer (outside their declared
        # ranges they would be no reading, which the reach does not follow)
        self.reads_input = {n: np.array([n in state_reads[name] for name in self.states])
                            for n in ("heading", "odometer") if n in self.domain}
        # per transition: the integer inputs its assignments read, split per value when
        # it fires (:meth:`_Reach.fire`): the odometer, then its beams in table order
        self.split_inputs: dict[str, list[str]] = {}
        for lst in self.trans.values():
            for tr, _g, _a, beams, _t in lst:
                assigned = {n for a in tr.assignments for n in a.expr.names()}
                self.split_inputs[tr.id] = [n for n in ("odometer", *beams) if n in assigned]
        self.constants = {k: Interval.point(v) for k, v in table.constants.items()}
        self.live = self._live_registers(state_reads)
        # the transitions whose guard reads held readings, registers and constants only:
        # once it failed on a lane's readings, it fails until the next scan (the
        # registers change only when a transition fires); the lane's column
        # ``q_<id>`` says whether it may still fire
        static = set(self.beams) | set(self.regs) | set(self.constants)
        self.held = {tr.id: "q_" + tr.id for lst in self.trans.values()
                     for tr, _g, _a, beams, _t in lst
                     if beams and tr.guard.names() <= static}

    def _live_registers(self, reads: dict[str, set[str]]) -> BoolArray:
        """Per state code and register (of :attr:`regs`): may the register's value in
        that state still be read (``reads``: :func:`_state_reads` per state) in a state
        reached before the register is assigned again? The answer may only err towards
        "live" (that keeps lanes apart; "dead" lets them join)."""
        table, regs = self.table, set(self.regs)
        live = {name: r & regs for name, r in reads.items()}
        changed = True
        while changed:
            changed = False
            for s in table.states:
                for tr in table.outgoing(s.name):
                    need = live[tr.target] - {a.register for a in tr.assignments}
                    if not need <= live[s.name]:
                        live[s.name] |= need
                        changed = True
        out = np.zeros((len(self.states), len(self.regs)), dtype=bool)
        for name, names in live.items():
            for reg in names:
                out[self.code[name], self.regs.index(reg)] = True
        return out

    def beam_guards(self, st: int) -> list[tuple[Any, list[str]]]:
        """The compiled guards of state code ``st`` that read a beam, with its beams."""
        return [(guard, beams) for _tr, guard, _a, beams, _t in self.trans[st] if beams]


def _state_reads(table: Table, state: str) -> set[str]:
    """The names a lane in ``state`` reads: its outputs, the invariants that hold in it,
    its transitions' guards and assignments.

    Assignments run in order, each seeing the values assigned before it
    (:mod:`fsm.engine`): a register an assignment reads after an earlier one of the
    same transition wrote it is not read from the state."""
    s = table.state(state)
    out: set[str] = set().union(*(o.names() for o in s.outputs.values()))
    for inv in table.invariants:
        if inv.states is None or state in inv.states:
            out |= inv.expr.names()
    for tr in table.outgoing(state):
        out |= tr.guard.names()
        written: set[str] = set()
        for a in tr.assignments:
            out |= a.expr.names() - written
            written.add(a.register)
    return out


def _cap(starts: IntArray, first: BoolArray, cap: int) -> IntArray:
    """Join runs of consecutive segments (starting at ``starts``) so that each sub-group
    (a new one where ``first``) has at most ``cap`` segments: returns the new starts."""
    gstart = np.flatnonzero(first)
    gsize = np.diff(np.r_[gstart, starts.size])
    big = gsize > cap
    if not big.any():
        return starts
    gid = np.repeat(np.arange(gstart.size), gsize)
    rank = np.arange(starts.size) - gstart[gid]
    bucket = np.where(big[gid], rank * cap // gsize[gid], rank)
    keep = np.r_[True, (gid[1:] != gid[:-1]) | (bucket[1:] != bucket[:-1])]
    return np.asarray(starts[keep])


class _Env(dict[str, Interval]):
    """The names a guard or an expression may read, per lane (:meth:`_Reach.env`): the
    constants, and each lane-dependent value (register, reading, heading, odometer)
    computed on its first read only.

    ``root(name)`` gives a value over the lanes the environment was made for, as they
    were then (their columns are a snapshot); ``idx`` selects this environment's lanes
    among them (``None``: all). A value written (a narrowing) stays with this
    environment: the root and the environments taken before do not see it.
    """

    def __init__(self, root: Callable[[str], Interval], idx: IntArray | None,
                 items: Mapping[str, Interval]) -> None:
        super().__init__(items)
        self._root = root
        self._idx = idx

    def __missing__(self, key: str) -> Interval:
        v = self._root(key)  # KeyError for a name it does not know
        if self._idx is not None and np.ndim(v.lo):
            v = v.take(self._idx)
        self[key] = v
        return v

    def take(self, idx: IntArray) -> _Env:
        """The lanes ``idx``: the values read so far are taken (constants, one value for
        all, stay), the others on their read."""
        got = {k: (v.take(idx) if np.ndim(v.lo) else v) for k, v in self.items()}
        return _Env(self._root, idx if self._idx is None else self._idx[idx], got)

    def copy(self) -> _Env:
        """The same lanes; writes to the copy stay with it."""
        return _Env(self._root, self._idx, self)


def _wrap(phi: Interval) -> Interval:
    """Enclosure of :func:`sim.vehicle.wrap_angle` (identity up to rounding inside
    (-pi, pi); the full circle where the box may wrap)."""
    ok = (phi.lo > -math.pi + 1e-6) & (phi.hi < math.pi - 1e-6)
    lo = np.where(ok, phi.lo - 8e-16 - 4e-16 * np.abs(phi.lo), -math.pi)
    hi = np.where(ok, phi.hi + 8e-16 + 4e-16 * np.abs(phi.hi), math.pi)
    return Interval(np.asarray(lo), np.asarray(hi))


def reach(table: Table, d: Interval, p: Interval, start: Interval,
          cfg: ReachConfig | None = None, lateral: Interval | None = None,
          heading: Interval | None = None, stop_mixed: BoolArray | None = None
          ) -> CellFacts:
    """Run the closed loop of ``table`` on every cell ``d x p`` [mm] with the moving car's
    front bumper starting ``start`` [mm] ahead of the rear car's rear bumper (the
    ``start_offset`` of :meth:`sim.world.World.paper`), for every scan phase of
    ``cfg.phases``. The start pose is offset by ``lateral`` [mm] (towards the road) and
    ``heading`` [rad] (default 0: on the centreline, straight); the sensor errors are
    those bounded by ``cfg`` (default none). The cells of ``stop_mixed`` (a mask) are
    no longer followed once both a parked and a refused run are possible
    (:attr:`CellFacts.stopped`).

    Returns
    -------
    CellFacts
        What may happen in each cell.
    """
    cfg = cfg if cfg is not None else ReachConfig()
    comp = _Compiled(table)
    if comp.unprovided:
        facts = CellFacts.empty(int(np.asarray(d.lo).shape[0]), [c for c, _ in comp.criteria])
        facts.may_error[:] = facts.must_error[:] = True
        facts.notes.append(f"the table declares input {', '.join(comp.unprovided)}, which the "
                           "simulator does not provide: the engine fails on the first tick "
                           "of every run with a missing input")
        return facts
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        # infinite bounds are part of the arithmetic (a possibly parallel beam)
        return _Reach(comp, d, p, start, cfg, lateral, heading, stop_mixed).run()


class _Reach:
    def __init__(self, comp: _Compiled, d: Interval, p: Interval, start: Interval,
                 cfg: ReachConfig, lateral: Interval | None = None,
                 heading: Interval | None = None, stop_mixed: BoolArray | None = None) -> None:
        self.comp, self.cfg = comp, cfg
        c = comp.table.constants
        self.veh = VehicleParams(W=c["W"], L=c["L"], l=c["l"], b=c["b"],
                                 theta_max=c["theta_max"], v_max=c.get("v_max", 500.0))
        v = self.veh
        n = int(np.asarray(d.lo).shape[0])
        self.n = n
        self.facts = CellFacts.empty(n, [cid for cid, _ in comp.criteria])
        self.facts.invariant = {iid: np.zeros(n, dtype=bool) for iid, *_ in comp.invariants}
        # the start pose of World.paper: ((-p - L) + off) - (L - b), y = 0, phi = 0
        self.x0 = ((-p - Interval.point(v.L)) + start) - Interval.point(v.L - v.b)
        zero = Interval.point(np.zeros(n))
        # World.with_start(Pose(x, 0 + lateral, 0 + heading)): exact float additions
        self.y0 = zero if lateral is None else Interval(
            np.broadcast_to(lateral.lo, (n,)).copy(), np.broadcast_to(lateral.hi, (n,)).copy())
        self.phi0 = zero if heading is None else Interval(
            np.broadcast_to(heading.lo, (n,)).copy(), np.broadcast_to(heading.hi, (n,)).copy())
        x_end = 2 * v.L
        kerb_lo = Interval(np.minimum(self.x0.lo - v.L, (-p - Interval.point(v.L)).lo) - 2000.0,
                           np.maximum(self.x0.hi - v.L, (-p - Interval.point(v.L)).hi) - 2000.0)
        self.x_end = x_end
        self.obst = geo.paper_obstacles(d, p, v.W, v.L, cfg.kerb_gap, cfg.kerb_depth,
                                        kerb_lo, max(x_end, v.L) + 2000.0)
        self.obst = {k: geo.Rect(*(Interval(np.broadcast_to(q.lo, (n,)).copy(),
                                            np.broadcast_to(q.hi, (n,)).copy())
                                   for q in (r.x0, r.x1, r.y0, r.y1)))
                     for k, r in self.obst.items()}
        self.edges = geo.Edges.of([self.obst[o] for o in OBSTACLES])
        self.row_y = -(Interval.point(v.W) + d)
        self.mounts = scanner_mounts(v)
        self.steps = cfg.scan_steps
        self.fold_at = max(cfg.phases, default=0)
        self.trace: list[tuple[int, dict[str, int]]] | None = None
        #: the give-ups so far: (first step, last step, cells, most lanes of one cell)
        self.gave: tuple[int, int, int, int] | None = None
        self.stop_mixed = (np.zeros(n, dtype=bool) if stop_mixed is None
                           else np.asarray(stop_mixed, dtype=bool))

    # -- lanes -------------------------------------------------------------
    def initial(self) -> _Lanes:
        comp, cfg = self.comp, self.cfg
        phases = np.asarray(cfg.phases, dtype=np.intp)
        cell = np.repeat(np.arange(self.n), phases.size)
        ph = np.tile(phases, self.n)
        m = cell.size
        cols: dict[str, NDArray[Any]] = {
            "cell": cell, "ph": ph,
            "st": np.full(m, comp.code[comp.table.initial.name], dtype=np.intp),
        }
        lanes = _Lanes(cols)
        lanes.set_iv("x", self.x0.take(cell))
        lanes.set_iv("y", self.y0.take(cell))
        lanes.set_iv("phi", self.phi0.take(cell))
        lanes.set_iv("s", Interval.point(np.zeros(m)))
        cols["path_hi"] = np.zeros(m)  # [mm] path length driven (odometer scale error)
        for r, init in comp.table.initial_registers.items():
            lanes.set_iv("r_" + r, Interval.point(np.full(m, init)))
        for b in comp.beams:
            lanes.set_iv("b_" + b, Interval.point(np.full(m, np.nan)))
            cols["b_" + b + "_nan"] = np.ones(m, dtype=bool)
            cols["b_" + b + "_val"] = np.zeros(m, dtype=bool)
            cols["b_" + b + "_pend"] = np.zeros(m, dtype=bool)
        if comp.beams:
            for q in ("x", "y", "phi"):
                lanes.set_iv("sc_" + q, lanes.iv(q))
        for col in comp.held.values():
            cols[col] = np.ones(m, dtype=bool)
        cols["dirty"] = np.ones(m, dtype=bool)  # added to its group since the last join
        return self.scan(lanes, np.asarray(ph == 0))

    def scan(self, lanes: _Lanes, mask: BoolArray) -> _Lanes:
        """A laser scan for the lanes in ``mask`` (their scan is due).

        Every beam's new reading is *pending*: the lane keeps the box of its pose at
        the scan (``sc_x``, ``sc_y``, ``sc_phi``), and a reading is enclosed from that
        box when the lane's state first reads the beam before the next scan
        (:meth:`read`): now for the beams of the lane's own state, later for a
        state it enters. A lane whose reading may jump (a beam at an obstacle's
        corner) is split, one lane per disjoint candidate reading.

        The readings the lane's state reads now are enclosed over each lane's box
        first. A lane for which a guard of its state that reads a beam is then
        undecided, or whose reading may jump, is cut into ``cfg.slices`` lanes along
        x and read again, so that the reading (and the guard it decides) is enclosed
        over a finer box: at a jump, each candidate reading then keeps only the
        slices that may read it, not the whole box (the runs that stop a scan later
        at an obstacle's corner are a sliver of the box, and the whole box would
        carry them through the manoeuvre). Slicing only sharpens the enclosure: each
        slice holds a part of the box and the slices cover it.
        """
        if not mask.any() or not self.comp.beams:
            return lanes
        # the scan box and the pending flags of every lane scanned, without a copy of
        # the lanes; only those whose state reads a beam now are read (and taken)
        lanes = lanes.view()
        c = lanes.cols
        for q in ("x", "y", "phi"):
            for e in ("_lo", "_hi"):
                c["sc_" + q + e] = np.where(mask, c[q + e], c["sc_" + q + e])
        for b in self.comp.beams:
            c["b_" + b + "_pend"] = c["b_" + b + "_pend"] | mask
        mask = mask & self.comp.use[c["st"]].any(axis=1)
        if not mask.any():
            return lanes
        idx = np.flatnonzero(mask)
        rest = lanes.take(np.flatnonzero(~mask))
        sub = lanes.take(idx)
        sub.cols["origin"] = np.arange(len(sub))
        read = self.read(sub.view())
        if self.cfg.slices > 1 and len(read):
            # every candidate reading of a coarse lane is read again from its slices
            coarse = np.zeros(len(sub), dtype=bool)
            coarse[read.cols["origin"][self.undecided(read)]] = True
            # a lane split at a reading jump: each candidate holds the whole box, though
            # only a part of it reads that candidate (the guards decide the rest)
            if self.cfg.slice_jumps:
                coarse |= np.bincount(read.cols["origin"], minlength=len(sub)) > 1
            if coarse.any():
                fine = self.slice(sub.take(np.flatnonzero(coarse)), "x", self.cfg.slices)
                fine.set_iv("sc_x", fine.iv("x"))
                read = _Lanes.concat([read.take(np.flatnonzero(~coarse[read.cols["origin"]])),
                                      self.read(fine)])
        del read.cols["origin"]
        return _Lanes.concat([rest, read]) if len(rest) else read

    def undecided(self, lanes: _Lanes) -> BoolArray:
        """Lanes where a guard of their state that reads a beam is undecided (may hold
        and may fail, or its reading may be missing)."""
        out = np.zeros(len(lanes), dtype=bool)
        env_all = self.env(lanes)
        for st in np.unique(lanes.cols["st"]):
            idx = np.flatnonzero(lanes.cols["st"] == st)
            env = env_all.take(idx)
            for guard, beams in self.comp.beam_guards(int(st)):
                g, _ = guard(env)
                assert isinstance(g, Bool3)
                bad = g.may_true & g.may_false
                for b in beams:
                    bad = bad | (lanes.cols["b_" + b + "_nan"][idx]
                                 & lanes.cols["b_" + b + "_val"][idx])
                out[idx] |= np.broadcast_to(bad, idx.shape)
        return out

    def read(self, sub: _Lanes) -> _Lanes:
        """The pending readings of the beams that each lane's state reads, enclosed over
        the lane's pose box at the scan (split at reading jumps); the others stay.
        Readings of a scan are held until the next one, so a reading enclosed late is
        the same reading."""
        lm = self.cfg.lidar
        use = self.comp.use[sub.cols["st"]]
        todo = np.zeros(len(sub), dtype=bool)
        for j, b in enumerate(self.comp.beams):
            todo |= sub.cols["b_" + b + "_pend"] & use[:, j]
        if not todo.any():
            return sub
        if not todo.all():
            return _Lanes.concat([sub.take(np.flatnonzero(~todo)),
                                  self.read(sub.take(np.flatnonzero(todo)))])
        # the heading's cosine and sine, once for every beam (carried as columns, so
        # that they follow the lanes through the splits below)
        phi = sub.iv("sc_phi")
        sub.set_iv("tmp_cos", iv.cos(phi))
        sub.set_iv("tmp_sin", iv.sin(phi))
        for j, b in enumerate(self.comp.beams):
            need = sub.cols["b_" + b + "_pend"] & self.comp.use[sub.cols["st"], j]
            if not need.any():
                continue
            keep = None if need.all() else sub.take(np.flatnonzero(~need))
            if keep is not None:
                sub = sub.take(np.flatnonzero(need))
            x, y, phi = sub.iv("sc_x"), sub.iv("sc_y"), sub.iv("sc_phi")
            c, s = sub.iv("tmp_cos"), sub.iv("tmp_sin")
            edges = self.edges.take(sub.cols["cell"])
            scanner, ang = BEAM_ANGLES[b]
            mx, my, _ = self.mounts[scanner]
            ox = x + c * Interval.point(mx) - s * Interval.point(my)
            oy = y + s * Interval.point(mx) + c * Interval.point(my)
            rb = geo.beam_range(ox, oy, phi + Interval.point(ang), edges)
            which, rd = geo.measure(rb, lm.range_min, lm.range_max, self.cfg.laser_abs,
                                    self.cfg.laser_rel)
            if which.size != len(sub) or (which != np.arange(len(sub))).any():
                sub = sub.take(which)
                if "dirty" in sub.cols:  # split at a reading jump
                    sub.cols["dirty"] = sub.cols["dirty"] | (np.bincount(which)[which] > 1)
            # a reading outside the input's declared range is no reading (the engine)
            dlo, dhi = self.comp.domain[b]
            inside = rd.may_val & (rd.hi >= dlo) & (rd.lo <= dhi)
            may_nan = rd.may_nan | (rd.may_val & ((rd.lo < dlo) | (rd.hi > dhi)))
            r_lo = np.where(inside, np.maximum(rd.lo, dlo), dlo)
            r_hi = np.where(inside, np.minimum(rd.hi, dhi), dlo)
            for suffix, val in (("_lo", r_lo), ("_hi", r_hi), ("_nan", may_nan),
                                ("_val", inside)):
                sub.cols["b_" + b + suffix] = val
            sub.cols["b_" + b + "_pend"] = np.zeros(len(sub), dtype=bool)
            if keep is not None and len(keep):
                sub = _Lanes.concat([keep, sub])
        for k in ("tmp_cos_lo", "tmp_cos_hi", "tmp_sin_lo", "tmp_sin_hi"):
            sub.cols.pop(k, None)
        return sub

    @staticmethod
    def slice(lanes: _Lanes, name: str, k: int) -> _Lanes:
        """Each lane cut into ``k`` lanes along ``name`` (a finer box per reading)."""
        if k <= 1 or not len(lanes):
            return lanes
        lo, hi = lanes.cols[name + "_lo"], lanes.cols[name + "_hi"]
        wide = np.flatnonzero(hi - lo > 1e-6)
        if not wide.size:
            return lanes
        narrow = lanes.take(np.flatnonzero(hi - lo <= 1e-6))
        w = lanes.take(np.repeat(wide, k))
        j = np.tile(np.arange(k), wide.size)
        wlo, whi = w.cols[name + "_lo"], w.cols[name + "_hi"]
        step = (whi - wlo) / k
        # cut points overlap by a hair, so the slices cover the box despite rounding
        new_lo = np.where(j == 0, wlo, wlo + j * step - 1e-9 - 1e-12 * np.abs(wlo))
        new_hi = np.where(j == k - 1, whi, wlo + (j + 1) * step + 1e-9 + 1e-12 * np.abs(whi))
        w.cols[name + "_lo"], w.cols[name + "_hi"] = new_lo, new_hi
        if "dirty" in w.cols:
            w.cols["dirty"] = np.ones(len(w), dtype=bool)
        return _Lanes.concat([narrow, w]) if len(narrow) else w

    def env(self, lanes: _Lanes) -> _Env:
        """The constants, registers, readings, compass heading and odometer count of the
        lanes as they are now, each computed when first read (:class:`_Env`)."""
        snap = lanes.view()
        regs, beams = self.comp.regs, self.comp.beams
        cache: dict[str, Interval] = {}

        def root(name: str) -> Interval:
            v = cache.get(name)
            if v is not None:
                return v
            if name in regs:
                v = snap.iv("r_" + name)
            elif name in beams:
                v = snap.iv("b_" + name)
            elif name == "heading":
                v = _wrap(self.compass_range(snap.iv("phi")))
            elif name == "odometer":
                s = self.odometer_range(snap)
                v = Interval(np.floor(s.lo + 1e-9), np.floor(s.hi + 1e-9))
            else:
                raise KeyError(name)
            cache[name] = v
            return v

        return _Env(root, None, self.comp.constants)

    def compass_range(self, phi: Interval) -> Interval:
        """Every heading ``phi + e`` the compass may read, ``|e| <= cfg.compass`` [rad]
        (before the wrap)."""
        c = self.cfg.compass
        if c == 0.0:
            return phi
        return Interval(np.nextafter(phi.lo - c, -np.inf), np.nextafter(phi.hi + c, np.inf))

    def odometer_error(self, lanes: _Lanes) -> FloatArray:
        """[mm] the most the measured distance may be off (scale error times path)."""
        return np.asarray(np.nextafter(self.cfg.odometer_rel * lanes.cols["path_hi"] * (1 + 1e-12),
                                       np.inf))

    def odometer_range(self, lanes: _Lanes) -> Interval:
        """Every measured distance [mm] the odometer may count (before the ticks)."""
        s = lanes.iv("s")
        if self.cfg.odometer_rel == 0.0:
            return s
        e = self.odometer_error(lanes)
        return Interval(np.nextafter(s.lo - e, -np.inf), np.nextafter(s.hi + e, np.inf))

    # -- one controller tick ------------------------------------------------
    def tick(self, lanes: _Lanes, k: int) -> tuple[_Lanes, Interval, Interval]:
        """Fire the transitions at step ``k`` (the steps moved so far: the lanes
        scanned at the end of the last step are told by it); returns the successor
        lanes and their commands."""
        comp, f = self.comp, self.facts
        lanes = self.read(lanes)  # the pending readings this tick's guards read
        ph = lanes.cols["ph"]
        # the lanes scanned at the end of the last step: their pose box is still the
        # box of the pose at the scan (no move since), the one their readings are of
        lanes.cols["fresh"] = (k >= ph) & ((k - ph) % self.steps == 0)
        lanes.cols["row"] = np.zeros(len(lanes), dtype=np.intp)
        for col in comp.held.values():
            lanes.cols[col] = lanes.cols[col] | lanes.cols["fresh"]  # new readings
        env_all = self.env(lanes)
        for name, reads in comp.reads_input.items():
            lo, hi = comp.domain[name]
            v = env_all[name]
            outside = ((v.lo < lo) | (v.hi > hi)) & reads[lanes.cols["st"]]
            if outside.any():
                # no reading in the engine: the reach does not follow that case
                f.may_error[lanes.cols["cell"][outside]] = True
                note = f"{name} may leave its declared range [{lo:g}, {hi:g}]"
                if note not in f.notes:
                    f.notes.append(note)
        parts: list[_Lanes] = []
        states = np.unique(lanes.cols["st"])
        for st in states:
            if states.size == 1:
                cur, env = lanes.view(), env_all.copy()
            else:
                idx = np.flatnonzero(lanes.cols["st"] == st)
                cur, env = lanes.take(idx), env_all.take(idx)
            for tr, guard, assigns, beams, target in comp.trans[int(st)]:
                if not len(cur):
                    break
                cur.cols["row"] = np.arange(len(cur))  # finds the lanes after a narrowing
                must_nan = np.zeros(len(cur), dtype=bool)
                may_nan = np.zeros(len(cur), dtype=bool)
                for b in beams:
                    must_nan |= ~cur.cols["b_" + b + "_val"]
                    may_nan |= cur.cols["b_" + b + "_nan"]
                g, err = guard(env)
                assert isinstance(g, Bool3)
                cells = cur.cols["cell"]
                f.may_error[cells[err & ~must_nan]] = True
                fire = g.may_true & ~must_nan
                stay = g.may_false | may_nan
                quiet = comp.held.get(tr.id)
                if quiet is not None:
                    # failed on these readings before (a join may have lost the narrowing)
                    fire = fire & cur.cols[quiet]
                    stay = stay | ~cur.cols[quiet]
                # the pose at which a lane enters a final state is judged: narrow it
                maybe = (fire & stay & cur.cols["fresh"]
                         if beams and target in comp.finals else None)
                if fire.any():
                    fi = np.flatnonzero(fire)
                    firing, fenv = cur.take(fi), env.take(fi)
                    if maybe is not None and maybe[fi].any():
                        firing = self.contract(firing, maybe[fi], guard, beams, True)
                        fenv = self.env(firing)
                    if len(firing):
                        parts.append(self.fire(firing, fenv, tr, guard, assigns, beams,
                                               target))
                if not stay.all():
                    si = np.flatnonzero(stay)
                    cur, env = cur.take(si), env.take(si)
                if len(cur) and not any(cur.cols["b_" + b + "_nan"].any() for b in beams):
                    # the guard failed on present readings: narrow them (a reading is
                    # held until the next scan) and the registers
                    nar = narrow_guard(tr.guard, False, env,
                                       set(beams) | set(comp.regs) | {"heading", "odometer"})
                    cur, env = self.apply_narrow(cur, env, nar, beams)
                if quiet is not None:
                    cur.cols[quiet] = np.zeros(len(cur), dtype=bool)
                if maybe is not None and len(cur):
                    was = maybe[cur.cols["row"]]
                    if was.any():
                        cur = self.contract(cur, was, guard, beams, False)
                        env = self.env(cur)
            if len(cur):
                parts.append(cur)
        parts = [p for p in parts if len(p)]  # a firing part may have lost every lane
        if not parts:
            none = Interval.point(np.zeros(0))
            return lanes.take(np.zeros(0, dtype=np.intp)), none, none
        out = _Lanes.concat(parts)
        del out.cols["fresh"], out.cols["row"]
        out = out.merge(self.cfg.per_group, comp.live, comp.regs, self.cfg.per_pose)
        # the states entered read their outputs' and invariants' beams now
        out = self.read(out)
        speed, steer = self.outputs(out)
        self.invariants(out, speed, steer)
        return out, speed, steer

    def invariants(self, lanes: _Lanes, speed: Interval, steer: Interval) -> None:
        """Mark the cells where a table invariant may fail after this tick."""
        if not self.comp.invariants or not len(lanes):
            return
        env = self.env(lanes)
        env["speed"], env["steer"] = speed, steer
        st = lanes.cols["st"]
        cells = lanes.cols["cell"]
        for iid, fn, beams, states in self.comp.invariants:
            g, err = fn(env)
            assert isinstance(g, Bool3)
            bad = np.broadcast_to(g.may_false | err, st.shape).copy()
            for b in beams:
                bad |= lanes.cols["b_" + b + "_nan"]
            if states is not None:
                bad &= np.isin(st, states)
            self.facts.invariant[iid][cells[bad]] = True

    def contract(self, lanes: _Lanes, which: BoolArray, guard: Any, beams: list[str],
                 want: bool) -> _Lanes:
        """The lanes ``which`` (scanned just before this tick, so their pose box is the
        box of the pose their readings are of) with their x box narrowed to where the
        guard may come out ``want`` (a contractor: fire, or not yet).

        The scan box is cut into :attr:`ReachConfig.contract` slices along x, the
        guard's beams are read again from each slice (:meth:`read`, the enclosure of
        the scan) and intersected with the lane's held readings (already narrowed by
        the guards decided before), and the guard is evaluated on each slice: a slice
        on which it cannot take the outcome holds no run of the lane, since every run's
        reading lies in its slice's enclosure. The lane becomes the hull of the slices
        kept (pose and readings); a lane with none is dropped. Every run of the lane
        that takes the outcome is in a slice kept, so the narrowed lanes still hold
        every run that takes it.
        """
        n_cut = self.cfg.contract
        wide = which & (lanes.cols["sc_x_hi"] - lanes.cols["sc_x_lo"] > 1e-3)
        if n_cut <= 1 or not wide.any():
            return lanes
        wi = np.flatnonzero(wide)
        sub = lanes.take(wi)
        sub.cols["origin"] = np.arange(len(sub))
        fine = self.slice(sub, "sc_x", n_cut)
        for b in beams:
            fine.cols["b_" + b + "_pend"] = np.ones(len(fine), dtype=bool)
        fine = self.read(fine)
        o = fine.cols["origin"]
        keep = np.ones(len(fine), dtype=bool)
        must_nan = np.zeros(len(fine), dtype=bool)
        may_nan = np.zeros(len(fine), dtype=bool)
        for b in beams:
            col = "b_" + b
            lo = np.maximum(fine.cols[col + "_lo"], sub.cols[col + "_lo"][o])
            hi = np.minimum(fine.cols[col + "_hi"], sub.cols[col + "_hi"][o])
            val = fine.cols[col + "_val"] & sub.cols[col + "_val"][o] & (lo <= hi)
            nan = fine.cols[col + "_nan"] & sub.cols[col + "_nan"][o]
            keep &= val | nan
            fine.cols[col + "_lo"] = np.where(val, lo, fine.cols[col + "_lo"])
            fine.cols[col + "_hi"] = np.where(val, hi, fine.cols[col + "_hi"])
            fine.cols[col + "_val"], fine.cols[col + "_nan"] = val, nan
            must_nan |= ~val
            may_nan |= nan
        g, _ = guard(self.env(fine))
        assert isinstance(g, Bool3)
        if want:
            keep &= np.broadcast_to(g.may_true, keep.shape) & ~must_nan
        else:
            keep &= np.broadcast_to(g.may_false, keep.shape) | may_nan
        kept = fine.take(np.flatnonzero(keep))
        ko = kept.cols["origin"]
        alive = np.zeros(len(sub), dtype=bool)
        alive[ko] = True
        hull = {"sc_x_lo": np.full(len(sub), np.inf), "sc_x_hi": np.full(len(sub), -np.inf)}
        np.minimum.at(hull["sc_x_lo"], ko, kept.cols["sc_x_lo"])
        np.maximum.at(hull["sc_x_hi"], ko, kept.cols["sc_x_hi"])
        for b in beams:
            col = "b_" + b
            lo, hi = np.full(len(sub), np.inf), np.full(len(sub), -np.inf)
            vk = kept.cols[col + "_val"]
            np.minimum.at(lo, ko[vk], kept.cols[col + "_lo"][vk])
            np.maximum.at(hi, ko[vk], kept.cols[col + "_hi"][vk])
            val = np.zeros(len(sub), dtype=bool)
            nan = np.zeros(len(sub), dtype=bool)
            val[ko[vk]] = True
            nan[ko[kept.cols[col + "_nan"]]] = True
            sub.cols[col + "_lo"] = np.where(val, lo, sub.cols[col + "_lo"])
            sub.cols[col + "_hi"] = np.where(val, hi, sub.cols[col + "_hi"])
            sub.cols[col + "_val"], sub.cols[col + "_nan"] = val, nan
        sub.cols["sc_x_lo"] = np.where(alive, hull["sc_x_lo"], sub.cols["sc_x_lo"])
        sub.cols["sc_x_hi"] = np.where(alive, hull["sc_x_hi"], sub.cols["sc_x_hi"])
        # the pose is the pose at the scan: x lies in the narrowed scan box too
        sub.cols["x_lo"] = np.maximum(sub.cols["x_lo"], sub.cols["sc_x_lo"])
        sub.cols["x_hi"] = np.minimum(sub.cols["x_hi"], sub.cols["sc_x_hi"])
        alive &= sub.cols["x_lo"] <= sub.cols["x_hi"]
        del sub.cols["origin"]
        sub = sub.take(np.flatnonzero(alive))
        rest = lanes.take(np.flatnonzero(~wide))
        return _Lanes.concat([rest, sub]) if len(rest) and len(sub) else (sub if len(sub)
                                                                          else rest)

    def apply_narrow(self, cur: _Lanes, env: _Env, nar: dict[str, Interval],
                     beams: list[str]) -> tuple[_Lanes, _Env]:
        """Write narrowed beams/registers back; drop lanes left empty."""
        keep = np.ones(len(cur), dtype=bool)
        for name, v in nar.items():
            if name == "heading":
                # heading = wrap(phi), the identity up to rounding where phi is in (-pi, pi)
                phi = cur.iv("phi")
                ok = (phi.lo > -math.pi + 1e-6) & (phi.hi < math.pi - 1e-6)
                c = self.cfg.compass
                lo = np.where(ok, np.maximum(phi.lo, v.lo - c - 1e-14 - 1e-15 * c), phi.lo)
                hi = np.where(ok, np.minimum(phi.hi, v.hi + c + 1e-14 + 1e-15 * c), phi.hi)
                keep &= lo <= hi
                cur.cols["phi_lo"], cur.cols["phi_hi"] = np.minimum(lo, hi), hi
                env[name] = Interval(np.maximum(env[name].lo, v.lo), np.minimum(env[name].hi,
                                                                                 v.hi))
                continue
            if name == "odometer":
                # odometer = floor(s + 1e-9): an integer in [ceil(lo), floor(hi)]
                a, b = np.ceil(v.lo - 1e-9), np.floor(v.hi + 1e-9)
                s_ = cur.iv("s")
                e = self.odometer_error(cur) if self.cfg.odometer_rel else 0.0
                lo = np.maximum(s_.lo, a - e - 1e-9 - 1e-12 * np.abs(a))
                hi = np.minimum(s_.hi, b + e + 1.0 - 1e-9 + 1e-12 * np.abs(b))
                keep &= lo <= hi
                cur.cols["s_lo"], cur.cols["s_hi"] = np.minimum(lo, hi), hi
                env[name] = Interval(np.maximum(env[name].lo, a), np.minimum(env[name].hi, b))
                continue
            col = ("b_" + name) if name in beams else ("r_" + name)
            if col + "_lo" not in cur.cols:
                continue
            lo = np.maximum(cur.cols[col + "_lo"], v.lo)
            hi = np.minimum(cur.cols[col + "_hi"], v.hi)
            empty = ~(lo <= hi)
            if name in beams:
                # an empty value part leaves only "no reading", if that was possible
                nan = cur.cols[col + "_nan"]
                cur.cols[col + "_val"] = cur.cols[col + "_val"] & ~empty
                keep &= ~empty | nan
            else:
                keep &= ~empty
            cur.cols[col + "_lo"], cur.cols[col + "_hi"] = np.where(empty, cur.cols[col + "_lo"],
                                                                    lo), \
                np.where(empty, cur.cols[col + "_hi"], hi)
            env[name] = Interval(cur.cols[col + "_lo"], cur.cols[col + "_hi"])
        if keep.all():
            return cur, env
        ki = np.flatnonzero(keep)
        return cur.take(ki), env.take(ki)

    def fire(self, lanes: _Lanes, env: _Env, tr: Any, guard: Any,
             assigns: list[tuple[str, Any]], beams: list[str], target: int) -> _Lanes:
        """The lanes that fire ``tr`` at this tick: readings present, narrowed, assigned.

        Where an assignment reads an integer-valued input (a laser reading, rounded to
        1 mm, or the odometer count) that may take a few values, the lane is split into
        one lane per value first, and the values for which the guard cannot hold are
        dropped: the registers latched from them are then exact, and a later guard on
        them (``R >= R_min``) decided per value rather than on a hull of values.
        """
        for b in beams:
            lanes.cols["b_" + b + "_nan"] = np.zeros(len(lanes), dtype=bool)
        for col in self.comp.held.values():
            # the guards of the state entered have not been tried on these readings
            lanes.cols[col] = np.ones(len(lanes), dtype=bool)
        names = set(beams) | set(self.comp.regs) | {"heading", "odometer"}
        nar = narrow_guard(tr.guard, True, env, names)
        lanes, env = self.apply_narrow(lanes, env, nar, beams)
        split = self.comp.split_inputs[tr.id]
        if split and len(lanes):
            mult = np.ones(len(lanes), dtype=np.intp)
            for name in split:
                lanes, env, mult = self.points(lanes, env, name, beams, mult)
            g, _ = guard(env)
            assert isinstance(g, Bool3)
            ok = np.flatnonzero(np.broadcast_to(g.may_true, (len(lanes),)))
            if ok.size < len(lanes):
                lanes, env = lanes.take(ok), env.take(ok)
            if len(lanes):
                lanes, env = self.apply_narrow(lanes, env, narrow_guard(tr.guard, True, env,
                                                                        names), beams)
        env = env.copy()
        cells = lanes.cols["cell"]
        for reg, fn in assigns:
            v, err = fn(env)
            assert isinstance(v, Interval)
            bad = err | ~np.isfinite(v.lo) | ~np.isfinite(v.hi)
            self.facts.may_error[cells[bad]] = True
            lo = np.where(np.isfinite(v.lo), v.lo, -1e300)
            hi = np.where(np.isfinite(v.hi), v.hi, 1e300)
            env[reg] = Interval(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
            lanes.set_iv("r_" + reg, env[reg])
        lanes.cols["st"] = np.full(len(lanes), target, dtype=np.intp)
        lanes.cols["dirty"] = np.ones(len(lanes), dtype=bool)
        return lanes

    def points(self, lanes: _Lanes, env: _Env, name: str, beams: list[str],
               mult: IntArray) -> tuple[_Lanes, _Env, IntArray]:
        """Lanes where the integer input ``name`` may take 2 or more values, split into
        one lane per value (the input, and for the odometer the distance box, narrowed
        to it), where the lane's split so far (``mult``) times the values stays within
        :attr:`ReachConfig.points`. The values cover the interval, so the lanes still hold every
        run. Returns the lanes, their environment and their new ``mult``."""
        v = env[name]
        lo, hi = np.broadcast_to(v.lo, (len(lanes),)), np.broadcast_to(v.hi, (len(lanes),))
        fin = np.isfinite(lo) & np.isfinite(hi) & (lo == np.round(lo)) & (hi == np.round(hi))
        cnt = np.where(fin, hi - lo + 1.0, 1.0)
        cut = fin & (cnt > 1.0) & (cnt * mult <= self.cfg.points)
        if not cut.any():
            return lanes, env, mult
        reps = np.where(cut, cnt, 1.0).astype(np.intp)
        idx = np.repeat(np.arange(len(lanes)), reps)
        j = np.arange(idx.size) - np.repeat(np.cumsum(reps) - reps, reps)
        lanes, env = lanes.take(idx), env.take(idx)
        c = cut[idx]
        val = lo[idx] + j
        nar = {name: Interval(np.where(c, val, lo[idx]), np.where(c, val, hi[idx]))}
        # apply_narrow drops no lane here: each value lies inside its lane's interval
        lanes, env = self.apply_narrow(lanes, env, nar, beams)
        return lanes, env, (mult * reps)[idx]

    def outputs(self, lanes: _Lanes) -> tuple[Interval, Interval]:
        """The commands of each lane's state [mm/s, rad] (after the tick)."""
        n = len(lanes)
        # two arrays each (Interval.point would share one: lo written, then overwritten)
        speed = Interval(np.zeros(n), np.zeros(n))
        steer = Interval(np.zeros(n), np.zeros(n))
        env_all = self.env(lanes)
        for st in np.unique(lanes.cols["st"]):
            idx = np.flatnonzero(lanes.cols["st"] == st)
            env = env_all.take(idx)
            fs, fz, reads = self.comp.outputs[int(st)]
            cells = lanes.cols["cell"][idx]
            for fn, out in ((fs, speed), (fz, steer)):
                v, err = fn(env)
                assert isinstance(v, Interval)
                bad = err | ~np.isfinite(v.lo) | ~np.isfinite(v.hi)
                for b in self.comp.beams:
                    if b in reads:
                        bad |= lanes.cols["b_" + b + "_nan"][idx]
                self.facts.may_error[cells[bad]] = True
                out.lo[idx] = np.broadcast_to(v.lo, idx.shape)
                out.hi[idx] = np.broadcast_to(v.hi, idx.shape)
        return speed, steer

    # -- the end of a lane --------------------------------------------------
    def park(self, lanes: _Lanes) -> None:
        """Judge the final pose of lanes that entered a final state."""
        if not len(lanes):
            return
        v, f = self.veh, self.facts
        cells = lanes.cols["cell"]
        x, y, phi = lanes.iv("x"), lanes.iv("y"), lanes.iv("phi")
        c, s = iv.cos(phi), iv.sin(phi)
        corners = geo.body_corners(x, y, c, s, v.W, v.L, v.b)
        xmin = Interval(np.min([q[0].lo for q in corners], axis=0),
                        np.min([q[0].hi for q in corners], axis=0))
        xmax = Interval(np.max([q[0].lo for q in corners], axis=0),
                        np.max([q[0].hi for q in corners], axis=0))
        cy = y + s * Interval.point(v.centre_offset)
        front, rear = self.obst["front_car"].take(cells), self.obst["rear_car"].take(cells)
        gap_front = front.x0 - xmax
        gap_rear = xmin - rear.x1
        half, _ = iv.divide(gap_front - gap_rear, Interval.point(2.0))
        metrics = {
            "heading_error": _wrap(phi),
            "lateral_offset": cy - self.row_y.take(cells),
            "gap_front": gap_front,
            "gap_rear": gap_rear,
            "centring_error": half,
        }
        for m, val in metrics.items():
            np.minimum.at(f.metric_lo[m], cells, val.lo)
            np.maximum.at(f.metric_hi[m], cells, val.hi)
        env = {**self.comp.constants, **metrics}
        for cid, fn in self.comp.criteria:
            g, err = fn(env)
            assert isinstance(g, Bool3)
            f.crit_may_fail[cid][cells[g.may_false | err]] = True
            f.crit_may_pass[cid][cells[g.may_true]] = True
        f.may_parked[cells] = True

    # -- the loop -----------------------------------------------------------
    def run(self) -> CellFacts:
        cfg, comp, f = self.cfg, self.comp, self.facts
        lanes = self.initial()
        # a start in contact is a collision at t = 0
        self.contact(lanes.cols["cell"], lanes.iv("x"), lanes.iv("y"), lanes.iv("phi"))
        n_steps = int(math.floor(cfg.t_max / cfg.dt + 1e-9))
        k = 0
        while len(lanes):
            lanes, speed, steer = self.tick(lanes, k)
            final = np.isin(lanes.cols["st"], list(comp.finals))
            if final.any():
                self.park(lanes.take(np.flatnonzero(final)))
                keep = np.flatnonzero(~final)
                lanes, speed, steer = lanes.take(keep), speed.take(keep), steer.take(keep)
            lanes, speed, steer = self.prune(lanes, speed, steer)
            if not len(lanes):
                break
            if k >= n_steps:
                f.may_timeout[lanes.cols["cell"]] = True
                break
            if len(lanes) > cfg.max_lanes * self.n:
                keep = self.give_up(lanes, k)
                lanes, speed, steer = lanes.take(keep), speed.take(keep), steer.take(keep)
                if not len(lanes):
                    break
            lanes = self.move(lanes, speed, steer, k)
            if self.trace is not None:
                self.trace.append((k, {comp.states[int(s_)]: int((lanes.cols["st"] == s_).sum())
                                       for s_ in np.unique(lanes.cols["st"])}))
            k += 1
        if self.gave is not None:
            first, last, cells, most = self.gave
            steps = f"step {first}" if first == last else f"steps {first} to {last}"
            f.notes.append(f"more than {cfg.max_lanes} lanes per cell of the batch on average at "
                           f"{steps}: gave up on the {cells} cell(s) with the most (up to "
                           f"{most} lanes)")
        return f

    def give_up(self, lanes: _Lanes, k: int) -> IntArray:
        """Give up on the cells with the most lanes, the fewest that bring the lanes
        within :attr:`ReachConfig.max_lanes` per cell of the batch; returns the lanes
        kept (of the other cells)."""
        cells = lanes.cols["cell"]
        counts = np.bincount(cells, minlength=self.n)
        order = np.argsort(-counts, kind="stable")
        excess = len(lanes) - self.cfg.max_lanes * self.n
        drop = order[:int(np.searchsorted(np.cumsum(counts[order]), excess)) + 1]
        self.facts.gave_up[drop] = True
        most = int(counts[drop[0]])
        g = self.gave
        self.gave = ((k, k, int(drop.size), most) if g is None
                     else (g[0], k, g[2] + int(drop.size), max(g[3], most)))
        return np.flatnonzero(~self.facts.gave_up[cells])

    def prune(self, lanes: _Lanes, speed: Interval, steer: Interval
              ) -> tuple[_Lanes, Interval, Interval]:
        """Drop the lanes of cells whose verdict this reach can no longer decide: a
        contact, an error or an invariant failure is possible, or (``stop_mixed``) both a
        parked and a refused run are."""
        f = self.facts
        mixed = self.stop_mixed & f.may_parked & f.may_refused
        f.stopped |= mixed
        dead = f.may_collide | f.may_error | mixed
        for bad in f.invariant.values():
            dead = dead | bad
        if not dead.any():
            return lanes, speed, steer
        keep = np.flatnonzero(~dead[lanes.cols["cell"]])
        if keep.size == len(lanes):
            return lanes, speed, steer
        return lanes.take(keep), speed.take(keep), steer.take(keep)

    def contact(self, cells: IntArray, x: Interval, y: Interval, phi: Interval) -> None:
        """Mark the ``cells`` (one per pose box) where the body at some pose of the box
        ``x, y, phi`` may touch an obstacle."""
        v, f = self.veh, self.facts
        # the body lies within reach of the rear axle: only lanes that near an obstacle
        # go through the separating-axis test
        reach_r = math.hypot(max(v.L - v.b, v.b), v.W / 2) + 1.0
        box: geo.BodyBox | None = None
        for o in OBSTACLES:
            r = self.obst[o]
            dx = np.maximum(0.0, np.maximum(r.x0.lo[cells] - x.hi, x.lo - r.x1.hi[cells]))
            dy = np.maximum(0.0, np.maximum(r.y0.lo[cells] - y.hi, y.lo - r.y1.hi[cells]))
            near = np.flatnonzero(dx * dx + dy * dy <= reach_r * reach_r)
            if not near.size:
                continue
            if box is None:
                box = geo.body_box(x, y, phi, v.W, v.L, v.b)
            hit = geo.may_touch(x.take(near), y.take(near), phi.take(near),
                                r.take(cells[near]), v.W, v.L, v.b, box.take(near))
            f.may_collide[cells[near][hit]] = True
            f.contact[o][cells[near][hit]] = True

    def move(self, lanes: _Lanes, speed: Interval, steer: Interval, k: int) -> _Lanes:
        """Limits, the arc step, the swept body, the odometer, the scan, the road's end."""
        cfg, v, f = self.cfg, self.veh, self.facts
        sp = Interval(np.clip(speed.lo, -v.v_max, v.v_max), np.clip(speed.hi, -v.v_max, v.v_max))
        sr = Interval(np.clip(steer.lo, -v.theta_max, v.theta_max),
                      np.clip(steer.hi, -v.theta_max, v.theta_max))
        x, y, phi = lanes.iv("x"), lanes.iv("y"), lanes.iv("phi")
        x1, y1, p1, ds = geo.step_arc(x, y, phi, sp, sr, cfg.dt, v.l)
        moving = (sp.lo != 0) | (sp.hi != 0)
        if moving.any():
            mi = np.flatnonzero(moving)
            dphi_abs = np.maximum(np.abs(p1.lo - phi.hi), np.abs(p1.hi - phi.lo))[mi]
            sx, sy, sphi = geo.swept_box(x.take(mi), y.take(mi), phi.take(mi), x1.take(mi),
                                         y1.take(mi), p1.take(mi), ds.take(mi), dphi_abs)
            self.contact(lanes.cols["cell"][mi], sx, sy, sphi)
        lanes.set_iv("x", x1)
        lanes.set_iv("y", y1)
        lanes.set_iv("phi", p1)
        lanes.set_iv("s", lanes.iv("s") + ds)
        lanes.cols["path_hi"] = np.nextafter(lanes.cols["path_hi"]
                                             + np.maximum(np.abs(ds.lo), np.abs(ds.hi)), np.inf)
        step = k + 1
        ph = lanes.cols["ph"]
        due = (step >= ph) & ((step - ph) % self.steps == 0)
        lanes = self.scan(lanes, np.asarray(due))
        if step == self.fold_at:
            # every phase has had its first scan: phases that differ by a multiple of
            # the scan period scan at the same steps from now on, and their lanes join
            # (phase 0 and phase `scan_steps` differed only by the scan at t = 0)
            lanes.cols["ph"] = lanes.cols["ph"] % self.steps
            lanes.cols["dirty"] = np.ones(len(lanes), dtype=bool)
        # the end of the road: x > x_end ends the run "refused"
        past_may = lanes.cols["x_hi"] > self.x_end
        if past_may.any():
            f.may_refused[lanes.cols["cell"][past_may]] = True
            stay = lanes.cols["x_lo"] <= self.x_end
            lanes = lanes.take(np.flatnonzero(stay))
            lanes.cols["x_hi"] = np.minimum(lanes.cols["x_hi"], self.x_end)
        return lanes
