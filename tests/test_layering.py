"""The import layering of the packages, checked on the source, not by convention.

``rules`` <- ``fsm`` <- ``verify`` <- the command line (``baliza``, ``baliza.commands``);
``sim`` knows no rule table and imports neither ``fsm`` nor ``verify``. Inside
``verify`` each subpackage may import only the layers below it (the table below).
Every import of the project is absolute (``baliza.*``): a bare ``rules`` or
``verify`` would resolve to whatever other distribution owns that name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: repository folder -> import name it installs as
FOLDERS = {"cli": "baliza", "rules": "baliza.rules", "fsm": "baliza.fsm",
           "sim": "baliza.sim", "verify": "baliza.verify"}

_BASE = {"baliza.rules", "baliza.verify.results", "baliza.verify.budget", "baliza.verify.progress"}

#: layer -> the layers it may import (besides itself)
ALLOWED: dict[str, set[str]] = {
    "baliza.rules": set(),
    "baliza.fsm": {"baliza.rules"},
    "baliza.sim": set(),
    "baliza.verify.results": {"baliza.rules"},
    "baliza.verify.budget": set(),
    "baliza.verify.progress": set(),
    "baliza.verify.blame": _BASE,
    "baliza.verify.solver": _BASE | {"baliza.fsm"},
    "baliza.verify.closedloop": _BASE | {"baliza.fsm", "baliza.sim"},
    "baliza.verify.geometry": _BASE | {"baliza.fsm", "baliza.sim", "baliza.verify.solver",
                                       "baliza.verify.closedloop"},
    "baliza.verify.sweep": _BASE | {"baliza.fsm", "baliza.sim", "baliza.verify.closedloop",
                                    "baliza.verify.geometry"},
    "baliza.verify.certify": _BASE | {"baliza.fsm", "baliza.sim", "baliza.verify.closedloop",
                                      "baliza.verify.geometry", "baliza.verify.sweep"},
    "baliza.verify.report": _BASE,
    "baliza.verify.checks": _BASE | {"baliza.fsm", "baliza.sim", "baliza.verify.solver",
                                     "baliza.verify.blame",
                                     "baliza.verify.closedloop", "baliza.verify.geometry",
                                     "baliza.verify.sweep", "baliza.verify.certify"},
    "baliza.verify.review": _BASE | {"baliza.fsm", "baliza.sim", "baliza.verify.solver",
                                     "baliza.verify.closedloop", "baliza.verify.geometry",
                                     "baliza.verify.sweep", "baliza.verify.report",
                                     "baliza.verify.checks", "baliza.verify.certify"},
    "baliza.verify.diff": _BASE | {"baliza.fsm", "baliza.sim", "baliza.verify.solver",
                                   "baliza.verify.closedloop", "baliza.verify.geometry",
                                   "baliza.verify.sweep", "baliza.verify.report",
                                   "baliza.verify.checks"},
    "baliza.verify": set(),
    "baliza": set(),
    "baliza.__main__": {"baliza.main"},
    "baliza.main": {"baliza.rules"},
    "baliza.commands": {"*"},
}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for folder, pkg in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            name = ".".join((pkg, *parts)).removesuffix(".__init__")
            out.append((name, path))
    return out


def layer(module: str) -> str:
    """The layer a module belongs to: the longest prefix named in :data:`ALLOWED`."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in ALLOWED:
            return prefix
    raise KeyError(module)


def _imports(name: str, path: Path) -> list[tuple[int, str]]:
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                found += [(node.lineno, f"{mod}.{a.name}" if not node.module else mod)
                          for a in node.names]
            elif node.module:
                found.append((node.lineno, node.module))
    return found


MODULES = _modules()


def test_every_folder_is_seen() -> None:
    layers = {layer(name) for name, _ in MODULES}
    assert layers == set(ALLOWED), set(ALLOWED) ^ layers


@pytest.mark.parametrize("name,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_follow_the_layers(name: str, path: Path) -> None:
    mine = layer(name)
    allowed = ALLOWED[mine]
    bad = []
    for line, mod in _imports(name, path):
        top = mod.split(".")[0]
        if top in ("rules", "fsm", "sim", "verify", "cli", "commands"):
            bad.append(f"{path.name}:{line}: bare '{mod}' (import it as baliza.{mod})")
        if top != "baliza":
            continue
        if mod == "baliza" and mine != "baliza.commands":
            bad.append(f"{path.name}:{line}: imports the root package")
            continue
        theirs = layer(mod)
        if theirs != mine and "*" not in allowed and theirs not in allowed:
            bad.append(f"{path.name}:{line}: {mine} may not import {mod} (layer {theirs})")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The check itself can fail: a sim module importing the engine is caught."""
    bad = tmp_path / "leak.py"
    bad.write_text("from baliza.fsm.engine import TableController\nimport verify\n")
    found = _imports("baliza.sim.leak", bad)
    assert [m for _, m in found] == ["baliza.fsm.engine", "verify"]
    assert layer("baliza.fsm.engine") not in ALLOWED[layer("baliza.sim.leak")]
