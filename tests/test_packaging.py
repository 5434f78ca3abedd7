"""The built wheel installs one top-level package, ``baliza``, and coexists with others.

Two distributions on the package index own the generic names ``rules`` (Django
authorization) and ``verify`` (an assertion library). baliza's folders have those
names in the repository but install under ``baliza``: this test builds the wheel,
installs it into a fresh virtual environment beside a dummy distribution that owns
top-level ``rules`` and ``verify`` packages, and shows that both import and that
``baliza verify`` still runs there.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _pip(*args: str, cwd: Path | None = None) -> None:
    proc = subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


@pytest.fixture(scope="module")
def wheels(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("wheels")
    build = tmp_path_factory.mktemp("build")
    # build from a copy of the sources: a work tree's build/ or egg-info may hold
    # stale files that setuptools would package
    src = build / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", ".mypy_cache", ".ruff_cache",
        ".hypothesis", ".pytest_cache", "out"))
    _pip("wheel", "--no-deps", "-q", "-w", str(out), str(src), cwd=build)
    dummy = tmp_path_factory.mktemp("dummy")
    (dummy / "pyproject.toml").write_text(textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=68"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "dummy-rules-verify"
        version = "1.0"
        [tool.setuptools]
        packages = ["rules", "verify"]
    """))
    for name in ("rules", "verify"):
        (dummy / name).mkdir()
        (dummy / name / "__init__.py").write_text(f"OWNER = 'dummy {name}'\n")
    _pip("wheel", "--no-deps", "-q", "-w", str(out), str(dummy), cwd=build)
    found = {p.name.split("-")[0]: p for p in out.glob("*.whl")}
    assert set(found) == {"baliza", "dummy_rules_verify"}, found
    return found


def test_wheel_installs_only_baliza(wheels: dict[str, Path]) -> None:
    names = zipfile.ZipFile(wheels["baliza"]).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"baliza", "baliza-0.1.0.dist-info"}, tops
    for expected in ("baliza/__main__.py", "baliza/rules/tables/paper.yaml",
                     "baliza/rules/schema.json", "baliza/verify/report/schema.json",
                     "baliza/verify/solver/__init__.py", "baliza/sim/batch.py",
                     "baliza/commands/check.py"):
        assert expected in names, expected


def test_coexists_with_top_level_rules_and_verify(wheels: dict[str, Path],
                                                  tmp_path: Path) -> None:
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True,
                   timeout=120)
    py = env_dir / "bin" / "python"
    _pip("--python", str(py), "install", "--no-deps", "-q",
         str(wheels["baliza"]), str(wheels["dummy_rules_verify"]))
    # baliza's dependencies come from this interpreter's site-packages, appended
    # after the fresh environment's own (a .pth line; its editable finder is not run)
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], capture_output=True, text=True,
                             check=True).stdout.strip()
    Path(purelib, "outer-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    probe = subprocess.run(
        [str(py), "-c", textwrap.dedent("""
            import rules, verify, baliza, baliza.rules, baliza.verify.checks
            print(rules.OWNER, '|', verify.OWNER, '|', baliza.rules.load('paper').id)
            print(baliza.__file__)
        """)], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert probe.returncode == 0, probe.stderr
    first, where = probe.stdout.splitlines()
    assert first == "dummy rules | dummy verify | paper"
    assert Path(where).is_relative_to(env_dir), where
    run = subprocess.run([str(env_dir / "bin" / "baliza"), "verify", "--search-budget", "3"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert "Traceback" not in run.stderr, run.stderr
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-2000:]  # paper: violated
    assert "verdict: VIOLATED" in run.stdout
    mod = subprocess.run([str(py), "-m", "baliza", "validate", "paper"], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=120)
    assert mod.returncode == 0 and mod.stdout.strip().endswith(": ok"), mod.stdout + mod.stderr
