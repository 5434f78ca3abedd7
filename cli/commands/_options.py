"""Checks of command-line values, run before any work starts.

Every command validates its options here first, so a bad value costs nothing and
always reads the same: ``baliza COMMAND: error: --OPTION: what is wrong`` (exit 2).
The bounds are named in the messages; they keep every run finite:

* :data:`MAX_STEPS` simulator steps per run (``t_max / dt``);
* :data:`MAX_RUNS` closed-loop runs per sweep (cells x seeds);
* output files only in directories that exist and are writable;
* plot files only with a suffix matplotlib writes (:data:`PLOT_SUFFIXES`).
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from baliza.main import UsageError

#: simulator steps of one run at most (t_max / dt); the default run has 6,000
MAX_STEPS = 1_000_000
#: closed-loop runs of one sweep at most (cells x seeds); Fig. 9 has 6,600
MAX_RUNS = 10_000_000
#: longest simulated time of one run [s]
MAX_T = 3600.0
#: plot formats
PLOT_SUFFIXES = (".png", ".svg", ".pdf")


def number(name: str, value: float | None, *, lo: float | None = None,
           hi: float | None = None, positive: bool = False) -> None:
    """``--NAME`` must be finite, ``> 0`` if ``positive``, and within ``[lo, hi]``."""
    if value is None:
        return
    flag = f"--{name.replace('_', '-')}"
    if not math.isfinite(value):
        raise UsageError(f"{flag}: must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise UsageError(f"{flag}: must be > 0, got {value:g}")
    if lo is not None and value < lo:
        raise UsageError(f"{flag}: must be >= {lo:g}, got {value:g}")
    if hi is not None and value > hi:
        raise UsageError(f"{flag}: must be <= {hi:g}, got {value:g}")


def integer(name: str, value: int | None, *, lo: int | None = None,
            hi: int | None = None) -> None:
    """``--NAME`` must be an integer within ``[lo, hi]``."""
    if value is None:
        return
    flag = f"--{name.replace('_', '-')}"
    if lo is not None and value < lo:
        raise UsageError(f"{flag}: must be >= {lo:,}, got {value:,}")
    if hi is not None and value > hi:
        raise UsageError(f"{flag}: must be <= {hi:,}, got {value:,}")


def time_step(dt: float, t_max: float) -> None:
    """``--dt`` and ``--t-max`` [s]: finite, positive, and at most :data:`MAX_STEPS` steps."""
    number("dt", dt, positive=True, hi=1.0)
    number("t_max", t_max, positive=True, hi=MAX_T)
    steps = t_max / dt
    if steps > MAX_STEPS:
        raise UsageError(f"--t-max / --dt = {steps:,.0f} simulator steps; at most {MAX_STEPS:,} "
                         "per run (raise --dt or lower --t-max)")


def output_file(name: str, path: str | None) -> None:
    """``--NAME FILE`` will be written: its directory must exist and be writable, and
    ``FILE`` must not be a directory."""
    if not path:
        return
    flag = f"--{name.replace('_', '-')}"
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag}: {path} is a directory, not a file")
    parent = p.parent  # Path(".") for a bare file name
    if not parent.is_dir():
        raise UsageError(f"{flag}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{flag}: directory {str(parent)!r} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{flag}: {path} is not writable")


def plot_file(name: str, path: str | None) -> None:
    """``--NAME FILE`` is a figure: a known suffix, in a writable directory."""
    if not path:
        return
    if Path(path).suffix.lower() not in PLOT_SUFFIXES:
        raise UsageError(f"--{name.replace('_', '-')}: {path} must end in "
                         f"{', '.join(PLOT_SUFFIXES)}")
    output_file(name, path)


def write_report(text: str, path: str | None) -> None:
    """Write ``text`` to ``path`` (UTF-8), or to stdout when ``path`` is ``None``;
    a file that cannot be written is a :class:`UsageError` (exit 2)."""
    if not path:
        sys.stdout.write(text)
        return
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc}") from None
