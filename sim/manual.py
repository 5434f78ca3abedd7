"""The paper's manual mode: a command script replayed through the same simulator.

A command file is CSV, one row per command change (the text of
:data:`COMMAND_FILE_FORMAT` is what ``baliza manual --help`` prints)::

    # time, speed, steering      <- comments: '#' to the end of the line
    t,speed,steer                # optional header; without it: t, speed, steer [rad]
    0.0,100,0
    2.5,-50,0.52
    4,-50,-10 deg                # a steering cell may carry its unit: deg or rad
    6.0,0,0

Each row holds from its time until the next row (zero-order hold); the last
row holds forever, or until ``finish_at`` [s] if given, when the controller
reports ``finished`` (the run ends ``parked``). :func:`load_commands` reports
every bad row at once (:class:`sim.errors.ScenarioErrors`), each with its line,
column and row number.
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from baliza.sim.errors import ScenarioError, ScenarioErrors
from baliza.sim.protocol import Command
from baliza.sim.vehicle import VehicleParams

#: Largest command file read [bytes].
MAX_BYTES = 16_000_000

#: What a command file may contain (``baliza manual --help`` prints this).
COMMAND_FILE_FORMAT = """\
COMMANDS.csv: one command per row, 'time,speed,steer', comma-separated:
  time   [s] from which the row holds; >= 0, strictly increasing
         (unit 's' or 'ms' may follow the number)
  speed  [mm/s] signed (negative: backwards); |speed| <= the vehicle's v_max
         (unit 'mm/s' or 'm/s' may follow the number)
  steer  [rad] signed (positive: left); |steer| <= the vehicle's theta_max
         (unit 'rad' or 'deg' may follow the number, e.g. '-10 deg')
An optional first row names the columns, in any order: t|time|time_s,
speed|speed_mm_s, and steer|steer_rad or steer_deg (bare steering numbers
in degrees). Blank lines and '#' comments (to the end of a line) are ignored.
Each row holds until the next one; the last holds until the run ends.
Every bad row is reported (FILE:LINE:COL: row N: ...), and nothing runs.
Example:
  t,speed,steer_deg      # a header (optional)
  0,100,0                # forward at 100 mm/s
  6.5,-50,-30            # backwards, wheels 30 deg to the right
  9,-50,0.2 rad          # units may be written per cell
  12,0,0"""

_ROLES = ("t", "speed", "steer")
#: header names -> (role, default unit of a bare number)
_HEADER: Mapping[str, tuple[str, str]] = {
    "t": ("t", "s"), "time": ("t", "s"), "t_s": ("t", "s"), "time_s": ("t", "s"),
    "speed": ("speed", "mm/s"), "speed_mm_s": ("speed", "mm/s"),
    "steer": ("steer", "rad"), "steer_rad": ("steer", "rad"), "steer_deg": ("steer", "deg"),
}
#: unit -> factor to the base unit (s, mm/s, rad), per role
_UNITS: Mapping[str, Mapping[str, float]] = {
    "t": {"s": 1.0, "ms": 1e-3},
    "speed": {"mm/s": 1.0, "m/s": 1000.0},
    "steer": {"rad": 1.0, "deg": math.pi / 180.0},
}
_CELL_RE = re.compile(
    r"^(?P<num>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity))"
    r"\s*(?P<unit>[a-zA-Z/]*)$", re.IGNORECASE)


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
    def from_csv(cls, path: str | Path, *, finish_at: float | None = None,
                 vehicle: VehicleParams | None = None) -> ScriptedController:
        """Load a command file (see the module docstring)."""
        return cls(load_commands(path, vehicle=vehicle), finish_at=finish_at)


# -- the reader ----------------------------------------------------------------------


def _cells(line: str) -> tuple[list[tuple[str, int]], str | None]:
    """The cells of one CSV line with their 1-based columns, a ``#`` comment cut off.

    Cells may be double-quoted (``""`` inside quotes is a quote). Returns the
    cells (stripped) and an error message (an unterminated quote), or ``None``.
    """
    cells: list[tuple[str, int]] = []
    i, n = 0, len(line)
    while True:
        while i < n and line[i] in " \t":
            i += 1
        start = i
        if i < n and line[i] == '"':
            buf, i = [], i + 1
            while True:
                if i >= n:
                    return cells, f"unterminated quote in column {start + 1}"
                if line[i] == '"':
                    if i + 1 < n and line[i + 1] == '"':
                        buf.append('"')
                        i += 2
                        continue
                    i += 1
                    break
                buf.append(line[i])
                i += 1
            while i < n and line[i] in " \t":
                i += 1
            cells.append(("".join(buf).strip(), start + 1))
            if i < n and line[i] == "#":
                return cells, None
            if i < n and line[i] != ",":
                return cells, f"text after a quoted cell in column {i + 1}"
        else:
            while i < n and line[i] not in ",#":
                i += 1
            cells.append((line[start:i].strip(), start + 1))
        if i >= n or line[i] == "#":
            return cells, None
        i += 1  # the comma


def _is_blank(cells: list[tuple[str, int]]) -> bool:
    return all(not c for c, _ in cells)


def _looks_numeric(cells: list[tuple[str, int]]) -> bool:
    return any(_CELL_RE.match(c) for c, _ in cells)


def _value(text: str, role: str, default_unit: str) -> tuple[float | None, str]:
    """A cell in the base unit of its role, or ``None`` and why not."""
    names = {"t": "time", "speed": "speed", "steer": "steer"}
    if not text:
        return None, f"{names[role]} is empty"
    m = _CELL_RE.match(text)
    if m is None:
        units = " or ".join(f"'{u}'" for u in _UNITS[role])
        return None, (f"{names[role]} {text!r} is not a number (optionally followed by "
                      f"{units})")
    unit = m["unit"].lower() or default_unit
    if unit not in _UNITS[role]:
        units = " or ".join(f"'{u}'" for u in _UNITS[role])
        return None, f"{names[role]} {text!r}: unit {m['unit']!r} is not {units}"
    num = float(m["num"])
    if not math.isfinite(num):
        return None, f"{names[role]} {text!r} is not finite"
    value = num * _UNITS[role][unit]
    if not math.isfinite(value):
        return None, f"{names[role]} {text!r} is out of range"
    return value, ""


def load_commands(path: str | Path, text: str | None = None, *,
                  vehicle: VehicleParams | None = None) -> list[CommandRow]:
    """Read a command CSV (the format of :data:`COMMAND_FILE_FORMAT`).

    Parameters
    ----------
    path : str or Path
        File to read (also used in messages).
    text : str, optional
        Content to parse instead of reading ``path``.
    vehicle : VehicleParams, optional
        With it, speeds beyond ``vehicle.v_max`` and steering beyond
        ``vehicle.theta_max`` are refused (the simulator would clip them
        silently); without it, the values are not bounded.

    Returns
    -------
    list of CommandRow

    Raises
    ------
    ScenarioError
        An unreadable, empty or oversized file.
    ScenarioErrors
        Every bad row (and a bad header), each with ``file:line:col`` and its
        row number: an unknown or repeated column, a wrong number of cells, a
        bad number or unit, a non-finite value, a negative or non-increasing
        time, a speed or steering beyond the vehicle's limits.
    """
    name = str(path)
    content = _read(path) if text is None else text
    errors: list[ScenarioError] = []

    def fail(msg: str, line: int, col: int | None = None) -> None:
        errors.append(ScenarioError(msg, file=name, line=line, col=col))

    lines = _lines(content, fail)
    if not lines and not errors:
        raise ScenarioError("empty command file (no rows)", file=name)
    columns: list[tuple[str | None, str]] = [("t", "s"), ("speed", "mm/s"), ("steer", "rad")]
    if lines and not _looks_numeric(lines[0][1]):
        header_line, header = lines.pop(0)
        columns = _header(header, header_line, fail)
    rows = _rows(lines, columns, vehicle, fail)
    if not lines and not errors:
        raise ScenarioError("no command rows (only a header)", file=name)
    if errors:
        raise ScenarioErrors(errors)
    return rows


_Fail = Callable[[str, int, int | None], None]


def _lines(content: str, fail: _Fail) -> list[tuple[int, list[tuple[str, int]]]]:
    """The non-blank lines of ``content`` as ``(line number, cells)``; bad lines to ``fail``."""
    lines: list[tuple[int, list[tuple[str, int]]]] = []
    for n, raw in enumerate(content.splitlines(), start=1):
        cells, problem = _cells(raw)
        if problem is not None:
            fail(problem, n, None)
            continue
        if not _is_blank(cells):
            lines.append((n, cells))
    return lines


def _rows(lines: list[tuple[int, list[tuple[str, int]]]],
          columns: list[tuple[str | None, str]], vehicle: VehicleParams | None,
          fail: _Fail) -> list[CommandRow]:
    """The command rows of the data ``lines`` (read as ``columns``); bad cells to ``fail``.

    A row with a bad cell is reported and left out; the rows after it are still
    checked (times against the largest time before them).
    """
    rows: list[CommandRow] = []
    last_t: float | None = None
    for row_no, (n, cells) in enumerate(lines, start=1):
        where = f"row {row_no}: "
        if len(cells) != len(columns):
            fail(f"{where}expected {len(columns)} columns, got {len(cells)}", n, None)
            continue
        got, col_of = _row_values(cells, columns, where, n, fail)
        t = got.get("t")
        if t is not None:
            _check_time(t, last_t, where, n, col_of["t"], fail)
            last_t = t if last_t is None else max(last_t, t)
        if vehicle is not None:
            _check_limits(got, col_of, vehicle, where, n, fail)
        if len(got) == 3:
            rows.append(CommandRow(got["t"], got["speed"], got["steer"]))
    return rows


def _row_values(cells: list[tuple[str, int]], columns: list[tuple[str | None, str]],
                where: str, n: int, fail: _Fail) -> tuple[dict[str, float], dict[str, int]]:
    """The values of one row by role (the good cells) and the column of each role."""
    got: dict[str, float] = {}
    col_of: dict[str, int] = {}
    for (role, unit), (cell, col) in zip(columns, cells, strict=True):
        if role is None:
            continue
        col_of[role] = col
        value, why = _value(cell, role, unit)
        if value is None:
            fail(where + why, n, col)
        else:
            got[role] = value
    return got, col_of


def _check_time(t: float, last_t: float | None, where: str, n: int, col: int,
                fail: _Fail) -> None:
    """Report a negative time or one not after ``last_t`` (the largest time before)."""
    if t < 0:
        fail(f"{where}time {t:g} s is negative", n, col)
    elif last_t is not None and t <= last_t:
        fail(f"{where}time {t:g} s does not increase (the row before holds from "
             f"{last_t:g} s)", n, col)


def _check_limits(got: Mapping[str, float], col_of: Mapping[str, int],
                  vehicle: VehicleParams, where: str, n: int, fail: _Fail) -> None:
    """Report a speed or steering beyond ``vehicle``'s limits."""
    sp, st = got.get("speed"), got.get("steer")
    if sp is not None and abs(sp) > vehicle.v_max:
        fail(f"{where}speed {sp:g} mm/s is beyond the vehicle's v_max = "
             f"{vehicle.v_max:g} mm/s", n, col_of["speed"])
    if st is not None and abs(st) > vehicle.theta_max:
        fail(f"{where}steer {st:.6g} rad ({math.degrees(st):.4g} deg) is beyond the "
             f"vehicle's theta_max = {vehicle.theta_max:.6g} rad "
             f"({math.degrees(vehicle.theta_max):.4g} deg)", n, col_of["steer"])


def _header(cells: list[tuple[str, int]], line: int,
            fail: _Fail) -> list[tuple[str | None, str]]:
    """The columns named by a header row: ``(role, default unit)`` per cell.

    An unknown or repeated name is reported and its column has role ``None``
    (its cells are not read), so the rows are still checked for what they hold.
    """
    columns: list[tuple[str | None, str]] = []
    seen: dict[str, str] = {}
    for cell, col in cells:
        key = cell.strip().lower()
        if key not in _HEADER:
            fail(f"header: unknown column {cell!r}; expected t (or time, time_s), speed (or "
                 "speed_mm_s) and steer (or steer_rad, steer_deg)", line, col)
            columns.append((None, ""))
            continue
        role, unit = _HEADER[key]
        if role in seen:
            fail(f"header: {cell!r} repeats the {role} column {seen[role]!r}", line, col)
            columns.append((None, ""))
            continue
        seen[role] = cell
        columns.append((role, unit))
    missing = [r for r in _ROLES if r not in seen]
    if missing:
        fail(f"header: no {' or '.join(missing)} column (need t, speed and steer or "
             "steer_deg)", line, 1)
    return columns


def _read(path: str | Path) -> str:
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise ScenarioError(f"file larger than {MAX_BYTES:,} bytes", file=str(p))
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc.strerror or exc}", file=str(p)) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ScenarioError(f"not UTF-8 text: {exc.reason}", file=str(p), line=line) from None
