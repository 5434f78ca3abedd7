"""Errors raised by the simulator package.

Every error the simulator raises on bad *input* (scenario files, fault specs,
command files, parameters) derives from :class:`SimError` and from
:class:`ValueError`, so callers (the CLI) can catch one type and print it.
"""

from __future__ import annotations

from collections.abc import Sequence


class SimError(Exception):
    """Base class of all simulator input errors."""


class ScenarioError(SimError, ValueError):
    """A scenario or command file is invalid.

    Parameters
    ----------
    message : str
        What is wrong, in words.
    file : str, optional
        Path of the offending file.
    line : int, optional
        1-based line number in ``file``.
    col : int, optional
        1-based column number in ``file``.

    Notes
    -----
    ``str(err)`` is ``"file:line:col: message"`` with the parts that are known.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        col: int | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.col = col
        super().__init__(self._render())

    def _render(self) -> str:
        where = []
        if self.file is not None:
            where.append(str(self.file))
        if self.line is not None:
            where.append(str(self.line))
            if self.col is not None:
                where.append(str(self.col))
        prefix = ":".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message


class ScenarioErrors(ScenarioError):
    """Several problems of one file (every bad row of a command file, say).

    Parameters
    ----------
    errors : sequence of ScenarioError
        The problems, in file order (at least one).

    Notes
    -----
    ``file``, ``line``, ``col`` and ``message`` are those of the first problem;
    ``str(err)`` is one line per problem.
    """

    def __init__(self, errors: Sequence[ScenarioError]) -> None:
        if not errors:
            raise ValueError("ScenarioErrors needs at least one error")
        self.errors: tuple[ScenarioError, ...] = tuple(errors)
        first = self.errors[0]
        super().__init__(first.message, file=first.file, line=first.line, col=first.col)

    def _render(self) -> str:
        return "\n".join(e._render() for e in self.errors)


class FaultSpecError(SimError, ValueError):
    """A fault specification string cannot be parsed.

    Parameters
    ----------
    spec : str
        The offending specification.
    reason : str
        Why it was rejected.
    """

    def __init__(self, spec: str, reason: str) -> None:
        self.spec = spec
        self.reason = reason
        super().__init__(f"bad fault spec {spec!r}: {reason}")
