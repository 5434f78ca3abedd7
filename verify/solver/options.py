"""The knobs of the z3 checks (:class:`Options`) and the budgeted queries they set.

Every query gets ``Options.rlimit`` z3 resource units (deterministic: the same
answers whatever the machine load) and a wall-clock backstop far above what any
query needs (``Options.timeout``); an answer cut by the backstop says so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import z3

from baliza.verify.budget import DEFAULT_BACKSTOP, DEFAULT_RLIMIT


@dataclass(frozen=True)
class Options:
    """Knobs of the z3 checks.

    Attributes
    ----------
    depth : int
        Bound of the bounded model checking (ticks).
    induction : int
        Largest ``k`` tried for k-induction.
    rlimit : int
        Budget of one solver query in z3 resource units: deterministic (the same
        verdicts whatever the machine load). 0 means no resource limit.
    timeout : float
        Wall-clock backstop of one solver query [s]; an answer cut by it is an
        ``unknown`` whose reason says it is machine-dependent.
    missing : bool
        Model missing readings (exact engine semantics; see :mod:`verify.solver.transition`).
    max_step : bool
        Assume the declared ``max_step`` of inputs (on by default): a present reading
        differs from the last present one by at most ``max_step`` times the ticks
        since it (across missing readings); a compass input (unit ``rad``, a range
        of one turn) is measured around the circle.
    odometer : str or None
        Input that moves with the sign of the commanded speed (an assumption).
    """

    depth: int = 10
    induction: int = 3
    rlimit: int = DEFAULT_RLIMIT
    timeout: float = DEFAULT_BACKSTOP
    missing: bool = True
    max_step: bool = True
    odometer: str | None = None

    @property
    def assumptions(self) -> list[str]:
        out = []
        if self.max_step:
            out.append("inputs change by at most their declared max_step per tick")
        if self.odometer:
            out.append(f"{self.odometer} moves with the sign of the commanded speed")
        if not self.missing:
            out.append("no reading is ever missing")
        return out


def budget_solver(rlimit: int, timeout: float, z3ctx: z3.Context) -> z3.Solver:
    """A solver in ``z3ctx`` whose every ``check`` gets ``rlimit`` resource units
    (deterministic) and at most ``timeout`` seconds (backstop)."""
    s = z3.Solver(ctx=z3ctx)
    if rlimit > 0:
        s.set("rlimit", int(rlimit))
    s.set("timeout", max(1, int(timeout * 1000)))
    return s


def unknown_reason(raw: str, rlimit: int, timeout: float, seconds: float) -> str:
    """A readable reason for an ``unknown`` answer of a :func:`budget_solver`.

    ``raw`` is ``solver.reason_unknown()``, ``seconds`` the wall time of the query:
    an answer cut near the wall-clock backstop is flagged as machine-dependent; any
    other cancellation is the deterministic resource limit."""
    if seconds >= 0.9 * timeout:
        return (f"wall-clock backstop of {timeout:g} s reached (machine-dependent; raise "
                f"--timeout or lower --rlimit): z3: {raw}")
    if raw in ("canceled", "timeout", "max. resource limit exceeded", "resource limits reached") \
            or "resource limit" in raw:
        return f"resource limit of {rlimit:,} z3 units exhausted (deterministic; see --rlimit)"
    return f"z3: {raw}"


def new_solver(options: Options, z3ctx: z3.Context) -> z3.Solver:
    """A solver in ``z3ctx`` with the budget of ``options`` (``rlimit`` per query,
    ``timeout`` backstop)."""
    return budget_solver(options.rlimit, options.timeout, z3ctx)


def timed_check(s: z3.Solver, options: Options, *assumptions: z3.BoolRef
                ) -> tuple[z3.CheckSatResult, str]:
    """``s.check(*assumptions)`` and, for ``unknown``, the reason (budget or backstop)."""
    t0 = time.perf_counter()
    try:
        res = s.check(*assumptions)
    except z3.Z3Exception as exc:
        # a limit reached inside a preprocessing step surfaces as an exception
        if "canceled" not in str(exc):
            raise
        return z3.unknown, unknown_reason("canceled", options.rlimit, options.timeout,
                                          time.perf_counter() - t0)
    if res != z3.unknown:
        return res, ""
    return res, unknown_reason(s.reason_unknown(), options.rlimit, options.timeout,
                               time.perf_counter() - t0)
