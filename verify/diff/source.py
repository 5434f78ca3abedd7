"""The two sides of a diff: a bundled table name, a rule file, or ``REV:PATH`` in git.

:func:`load_side` reads one side. A spec that names an existing file or a bundled
table is read by :func:`baliza.rules.loader.read_source`; otherwise a spec of the
form ``REV:PATH`` (``HEAD~1:rules/tables/paper.yaml``) is read with
``git show REV:PATH``, run without a shell (a list argv) in the working
directory. Every failure is a :class:`~baliza.rules.errors.FileError` at
``SPEC:1:1`` (the command line reports it, exit 2); the text is then loaded by
:func:`baliza.rules.loader.load_text` with the spec as its file name, so that a
bad table at a revision is reported as ``REV:PATH:LINE:COL: error: ...``.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

from baliza.rules.errors import FileError, Loc, RuleError, RuleErrors
from baliza.rules.loader import MAX_FILE_BYTES, load_text, read_source
from baliza.rules.model import Table
from baliza.rules.yamlnode import Node, parse_yaml

#: Seconds ``git show`` may take.
GIT_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class Side:
    """One table of a diff.

    Attributes
    ----------
    spec : str
        How the user named it (a table name, a path or ``REV:PATH``).
    table : Table
        The loaded table; its locations name :attr:`file`.
    text : str
        The YAML text.
    file : str
        The file name of every location (``REV:PATH`` for a revision).
    revision : str or None
        The git revision, for a ``REV:PATH`` spec.
    path : str
        The file in the working tree (``PATH`` of a revision; :attr:`file` otherwise).
    root : Node
        The positioned YAML nodes (locations of keys the model does not keep).
    """

    spec: str
    table: Table
    text: str
    file: str
    revision: str | None
    path: str
    root: Node

    @property
    def replayable(self) -> str:
        """What ``baliza sim`` can be given for this side (a revision must be checked
        out first: ``git show REV:PATH > FILE``)."""
        return self.spec if self.revision is None else self.path


def git_show(revision: str, path: str, spec: str) -> str:
    """The text of ``path`` at ``revision`` (``git show REV:PATH``, no shell)."""
    loc = Loc(spec, 1, 1)
    if not revision or revision.startswith("-") or not path:
        raise FileError(f"not a file, a bundled table or REV:PATH: '{spec}'", loc)
    try:
        proc = subprocess.run(["git", "show", f"{revision}:{path}"], capture_output=True,
                              timeout=GIT_TIMEOUT_S, check=False)
    except FileNotFoundError:
        raise FileError("git is not installed; a REV:PATH needs git", loc) from None
    except subprocess.TimeoutExpired:
        raise FileError(f"git show took longer than {GIT_TIMEOUT_S:g} s", loc) from None
    if proc.returncode != 0:
        why = proc.stderr.decode("utf-8", "replace").strip().splitlines()
        raise FileError(f"git show {revision}:{path} failed: {why[0] if why else 'no output'}",
                        loc)
    data = proc.stdout
    if len(data) > MAX_FILE_BYTES:
        raise FileError(f"file too large (limit {MAX_FILE_BYTES} bytes)", loc)
    if b"\x00" in data:
        raise FileError("binary file (contains NUL bytes), not a YAML rule table", loc)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise FileError("not UTF-8 text; save the file as UTF-8", loc) from None
    return text[1:] if text.startswith("\ufeff") else text


def read_side(spec: str) -> tuple[str, str, str | None, str]:
    """``(text, file name, revision, path)`` of a spec (see the module docstring)."""
    try:
        text, name = read_source(spec)
        return text, name, None, name
    except FileError:
        rev, sep, path = spec.partition(":")
        if not sep or Path(spec).exists() or len(rev) == 1:  # len 1: a Windows drive
            raise
    return git_show(rev, path, spec), spec, rev, path


def load_side(spec: str) -> Side:
    """Read and load one side of a diff.

    Raises
    ------
    RuleErrors
        The spec cannot be read, or the table does not load (every problem).

    Examples
    --------
    >>> side = load_side("paper")
    >>> side.table.id, side.revision
    ('paper', None)
    """
    try:
        text, name, rev, path = read_side(spec)
    except RuleError as exc:
        raise RuleErrors([exc]) from None
    table = load_text(text, name)
    return Side(spec, table, text, name, rev, path, parse_yaml(text, name))
