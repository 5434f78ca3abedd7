"""The docstring examples of every module of the installed ``baliza`` package.

They are collected through the import names (``baliza.rules.expr``, ...), not the
repository paths, so every example runs against the package as installed.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

#: the root package and the packages mapped into it (each has a folder of its own,
#: so each is walked through its own ``__path__``)
PACKAGES = ("baliza", "baliza.commands", "baliza.rules", "baliza.fsm", "baliza.sim",
            "baliza.verify")


def _modules() -> list[str]:
    names = set(PACKAGES)
    for pkg in PACKAGES:
        module = importlib.import_module(pkg)
        for info in pkgutil.walk_packages(module.__path__, prefix=pkg + "."):
            names.add(info.name)
    return sorted(n for n in names if not n.endswith("__main__"))


def test_modules_found() -> None:
    """The walk sees every package folder (a mapping it missed would skip examples)."""
    names = _modules()
    for expected in ("baliza.rules.expr", "baliza.verify.solver.encode", "baliza.sim.batch",
                     "baliza.commands.check"):
        assert expected in names
    assert len(_with_examples()) >= 9


def _with_examples() -> list[str]:
    finder = doctest.DocTestFinder()
    out = []
    for name in _modules():
        module = importlib.import_module(name)
        if any(t.examples for t in finder.find(module, name)):
            out.append(name)
    return out


@pytest.mark.parametrize("name", _with_examples())
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(module, name) if t.examples]
    assert tests, name
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_every_module_imports() -> None:
    """Every module of the package imports (no stale import path survives a move)."""
    for name in _modules():
        importlib.import_module(name)
