"""The paper's manual mode: a command script replayed through the same simulator.

A command file is CSV with a header and one row per command change::

    t,speed,steer            # s, mm/s, rad   (or a column steer_deg in degrees)
    0.0,100,0
    2.5,-50,0.52
    6.0,0,0

Each row holds from its time until the next row (zero-order hold); the last
row holds forever, or until ``finish_at`` [s] if given, when the controller
reports ``finished`` (the run ends ``parked``). Blank lines and lines starting
with ``#`` are ignored.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from baliza.sim.errors import ScenarioError
from baliza.sim.protocol import Command


@dataclass(frozen=True)
class CommandRow:
    """One scripted command.

    Attributes
    ----------
    t : float
        Time from which the command holds [s].
    speed : float
        Speed [mm/s].
    steer : float
        Steering [rad].
    """

    t: float
    speed: float
    steer: float


class ScriptedController:
    """A :class:`sim.protocol.Controller` that replays a command script.

    Parameters
    ----------
    rows : sequence of CommandRow or (t, speed, steer) tuples
        Times strictly increasing [s], speeds [mm/s], steering [rad].
    finish_at : float, optional
        Time [s] at which the script declares itself finished.

    Notes
    -----
    States: ``SCRIPT`` while replaying, ``IDLE`` before the first row,
    ``DONE`` once finished. ``last_transition`` is ``row<i>`` on the tick a
    new row takes over (``i`` is 1-based), so traces show where the script
    switched commands.
    """

    def __init__(
        self,
        rows: Sequence[CommandRow | tuple[float, float, float]],
        *,
        finish_at: float | None = None,
    ) -> None:
        parsed = [r if isinstance(r, CommandRow) else CommandRow(*map(float, r)) for r in rows]
        for i, r in enumerate(parsed):
            if not all(math.isfinite(v) for v in (r.t, r.speed, r.steer)):
                raise ValueError(f"row {i + 1}: non-finite value in {r}")
            if i and r.t <= parsed[i - 1].t:
                raise ValueError(f"row {i + 1}: times must increase strictly")
        self.rows: tuple[CommandRow, ...] = tuple(parsed)
        self._times = [r.t for r in self.rows]
        self.finish_at = finish_at
        self.reset()

    def reset(self) -> None:
        """Back to before the first row."""
        self._state = "IDLE"
        self._current = -1
        self._transition: str | None = None
        self._finished = False

    @property
    def state(self) -> str:
        """``IDLE``, ``SCRIPT`` or ``DONE``."""
        return self._state

    @property
    def finished(self) -> bool:
        """True once ``t >= finish_at``."""
        return self._finished

    @property
    def last_transition(self) -> str | None:
        """``row<i>`` when row ``i`` took over on the last tick, else None."""
        return self._transition

    def step(self, readings: Mapping[str, float], t: float) -> Command:
        """Command of the row active at ``t`` [s] (readings are ignored)."""
        self._transition = None
        if self.finish_at is not None and t >= self.finish_at:
            self._finished = True
            self._state = "DONE"
            return Command(0.0, 0.0)
        i = bisect.bisect_right(self._times, t + 1e-12) - 1
        if i != self._current:
            self._current = i
            if i >= 0:
                self._transition = f"row{i + 1}"
        if i < 0:
            self._state = "IDLE"
            return Command(0.0, 0.0)
        self._state = "SCRIPT"
        r = self.rows[i]
        return Command(r.speed, r.steer)

    @classmethod
    def from_csv(cls, path: str | Path, *, finish_at: float | None = None) -> ScriptedController:
        """Load a command file (see the module docstring)."""
        return cls(load_commands(path), finish_at=finish_at)


def load_commands(path: str | Path, text: str | None = None) -> list[CommandRow]:
    """Read a command CSV.

    Parameters
    ----------
    path : str or Path
        File to read (also used in messages).
    text : str, optional
        Content to parse instead of reading ``path``.

    Returns
    -------
    list of CommandRow

    Raises
    ------
    ScenarioError
        With ``file:line`` for a missing header column, a bad number or
        non-increasing times.
    """
    name = str(path)
    content = Path(path).read_text(encoding="utf-8") if text is None else text
    lines = [
        (n, line)
        for n, line in enumerate(content.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise ScenarioError("empty command file", file=name)
    header_line, header = lines[0]
    cols = [c.strip().lower() for c in next(csv.reader(io.StringIO(header)))]
    if "t" not in cols or "speed" not in cols or not ({"steer", "steer_deg"} & set(cols)):
        raise ScenarioError(
            f"header must name columns t, speed and steer (rad) or steer_deg, got {cols}",
            file=name,
            line=header_line,
        )
    it, isp = cols.index("t"), cols.index("speed")
    in_deg = "steer" not in cols
    ist = cols.index("steer_deg" if in_deg else "steer")
    rows: list[CommandRow] = []
    for n, line in lines[1:]:
        cells = next(csv.reader(io.StringIO(line)))
        if len(cells) != len(cols):
            raise ScenarioError(
                f"expected {len(cols)} columns, got {len(cells)}", file=name, line=n
            )
        try:
            t, sp, st = (float(cells[i]) for i in (it, isp, ist))
        except ValueError as exc:
            raise ScenarioError(f"not a number: {exc}", file=name, line=n) from None
        if not all(math.isfinite(v) for v in (t, sp, st)):
            raise ScenarioError("values must be finite", file=name, line=n)
        if rows and t <= rows[-1].t:
            raise ScenarioError(f"time {t} does not increase", file=name, line=n)
        if t < 0:
            raise ScenarioError(f"time {t} is negative", file=name, line=n)
        rows.append(CommandRow(t, sp, math.radians(st) if in_deg else st))
    if not rows:
        raise ScenarioError("no command rows", file=name)
    return rows
