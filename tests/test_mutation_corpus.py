"""Every command on tables we did not write: seeded mutants of the bundled tables.

The corpus (:mod:`baliza.rules.mutate`: operators swapped, signs flipped,
transitions deleted, targets swapped, numbers perturbed, units dropped) is built
from the bundled tables, 100 mutants each, seed 1. ``validate`` runs on all of
them, the other commands on a seeded sample (the whole corpus runs
in ``benchmarks/bench_mutants.py``). On every mutant, every command must end in a
verdict or a clear error: never exit 4 (an internal error), never a traceback,
and exit 2 only with ``FILE:LINE:COL: error:`` lines.
"""

from __future__ import annotations

import random
import re
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import bundled_tables
from baliza.rules.mutate import OPERATORS, Mutant, mutants

PER_TABLE = 100
SEED = 1
LOCATED = re.compile(r"^(.+):(\d+):(\d+): error: ")


def corpus() -> list[tuple[str, Mutant]]:
    out = []
    for name, path in bundled_tables().items():
        text = Path(path).read_text(encoding="utf-8")
        out += [(name, m) for m in mutants(text, PER_TABLE, seed=SEED)]
    return out


CORPUS = corpus()


def _sample(k: int, seed: int) -> list[tuple[str, Mutant]]:
    return random.Random(seed).sample(CORPUS, k)


def _ids(cases: list[tuple[str, Mutant]]) -> list[str]:
    return [f"{n}:{m.operator}:{m.line}" for n, m in cases]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    root = tmp_path_factory.mktemp("mutants")
    out = {}
    for i, (name, m) in enumerate(CORPUS):
        p = root / f"{name}-{i:03d}-{m.operator}.yaml"
        p.write_text(m.text, encoding="utf-8")
        out[id(m)] = p
    return out


def _judge(argv: list[str], path: Path, capsys: pytest.CaptureFixture[str],
           allowed: set[int]) -> int:
    code = main(argv)
    out = capsys.readouterr()
    assert "Traceback" not in out.err and "Traceback" not in out.out, out.err
    assert code != 4, f"internal error on {path.name}: {out.err}"
    assert code in allowed, (code, out.err[-2000:])
    if code == 2:
        lines = [ln for ln in out.err.splitlines() if ln.strip()]
        assert lines, f"exit 2 without a message on {path.name}"
        for ln in lines:
            m = LOCATED.match(ln)
            assert m and Path(m[1]).name == path.name, f"exit 2 without FILE:LINE:COL: {ln}"
    return code


def test_corpus_covers_every_operator() -> None:
    assert len(CORPUS) == PER_TABLE * len(bundled_tables())
    assert {m.operator for _, m in CORPUS} == set(OPERATORS)


DIAGRAM = {id(m) for _, m in _sample(60, 5)}


def test_validate_on_every_mutant_and_diagram_on_a_sample(
        files: dict[int, Path], capsys: pytest.CaptureFixture[str]) -> None:
    codes = {0: 0, 2: 0}
    for _, m in CORPUS:
        path = files[id(m)]
        code = _judge(["validate", str(path)], path, capsys, {0, 2})
        codes[code] += 1
        if id(m) in DIAGRAM:
            _judge(["diagram", str(path)], path, capsys, {0, 2} if code == 2 else {0})
    assert codes[0] > 0 and codes[2] > 0  # the corpus has both valid and invalid mutants


CHECK = _sample(8, 2)


@pytest.mark.parametrize("case", CHECK, ids=_ids(CHECK))
def test_check(case: tuple[str, Mutant], files: dict[int, Path],
               capsys: pytest.CaptureFixture[str]) -> None:
    path = files[id(case[1])]
    _judge(["check", str(path), "--format", "json", "--rlimit", "300000", "--depth", "4",
            "--induction", "1", "--timeout", "10"], path, capsys, {0, 1, 2, 3})


DIFF = _sample(2, 5)


@pytest.mark.parametrize("case", DIFF, ids=_ids(DIFF))
def test_diff(case: tuple[str, Mutant], files: dict[int, Path],
              capsys: pytest.CaptureFixture[str]) -> None:
    path = files[id(case[1])]
    _judge(["diff", bundled_tables()[case[0]], str(path), "--format", "json", "--rlimit",
            "300000", "--depth", "4", "--timeout", "10"], path, capsys, {0, 1, 2, 3})


SIM = _sample(10, 3)


@pytest.mark.parametrize("case", SIM, ids=_ids(SIM))
def test_sim(case: tuple[str, Mutant], files: dict[int, Path],
             capsys: pytest.CaptureFixture[str]) -> None:
    path = files[id(case[1])]
    _judge(["sim", str(path), "--d", "65", "--p", "900", "--t-max", "60", "--json"], path,
           capsys, {0, 2})


SLOW = _sample(2, 4)


@pytest.mark.slow
@pytest.mark.parametrize("case", SLOW, ids=_ids(SLOW))
def test_verify_sweep_search_certify(case: tuple[str, Mutant], files: dict[int, Path],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = files[id(case[1])]
    _judge(["verify", str(path), "--search-budget", "2", "--rlimit", "300000", "--depth", "4",
            "--induction", "1", "--timeout", "10"], path, capsys, {0, 1, 2, 3})
    _judge(["sweep", str(path), "--d", "45:90:2", "--p", "800:900:2", "--workers", "1",
            "--quiet", "--t-max", "60"], path, capsys, {0, 2})
    _judge(["search", str(path), "--budget", "3", "--shrink-budget", "0", "--t-max", "60"],
           path, capsys, {0, 1, 2})
    _judge(["certify", str(path), "--d", "60:62.5", "--p", "900:902.5", "--workers", "1",
            "--json"], path, capsys, {0, 1, 2, 3})
