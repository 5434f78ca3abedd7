"""Progress of a long check on stderr: which group runs, how many of its items are
done and left.

The checks call :func:`note` (``phase``, ``done``, ``total``); nothing is shown
unless a :class:`Progress` is installed with :func:`showing` (the command line
does so). It stays silent for the first :attr:`Progress.after` seconds, so short
runs print nothing; then, on a terminal, one line redrawn in place (a bar), and
otherwise a plain line when a group starts and at most every
:attr:`Progress.every` seconds within one. Progress never changes
what is checked or in which order: it only reads the counts.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from contextvars import ContextVar
from typing import TextIO

_CURRENT: ContextVar[Progress | None] = ContextVar("baliza_progress", default=None)


class Progress:
    """Writes progress lines to ``stream`` once ``after`` seconds [s] have passed.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> p = Progress(out, after=0.0, tty=False)
    >>> p.update("guards", 0, 4); p.update("guards", 1, 4); p.update("liveness", 0, 6)
    >>> print(out.getvalue(), end="")
    baliza: guards 0/4 (4 left)
    baliza: liveness 0/6 (6 left)
    """

    def __init__(self, stream: TextIO, after: float = 2.0, tty: bool | None = None,
                 every: float = 5.0) -> None:
        self.stream, self.after, self.every = stream, after, every
        self.tty = stream.isatty() if tty is None else tty
        self.t0 = time.perf_counter()
        self._last: tuple[str, float] | None = None
        self._drawn = False

    def update(self, phase: str, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.t0
        if elapsed < self.after:
            return
        left = max(total - done, 0)
        if self.tty:
            width = 20
            full = width * done // total if total else width
            bar = "#" * full + "." * (width - full)
            self.stream.write(f"\rbaliza: [{bar}] {phase} {done}/{total} ({left} left) "
                              f"{elapsed:5.1f} s\x1b[K")
            self._drawn = True
        else:
            if self._last is None or self._last[0] != phase \
                    or elapsed - self._last[1] >= self.every:
                self.stream.write(f"baliza: {phase} {done}/{total} ({left} left)\n")
                self._last = (phase, elapsed)
        self.stream.flush()

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


@contextlib.contextmanager
def showing(progress: Progress) -> Iterator[Progress]:
    """Install ``progress`` for the checks run inside the ``with`` block."""
    token = _CURRENT.set(progress)
    try:
        yield progress
    finally:
        _CURRENT.reset(token)
        progress.close()


def note(phase: str, done: int, total: int) -> None:
    """Report that ``done`` of ``total`` items of ``phase`` are done (no-op unless a
    :class:`Progress` is installed)."""
    p = _CURRENT.get()
    if p is not None:
        p.update(phase, done, total)
