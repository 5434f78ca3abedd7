"""The bad-input corpus: one file per failure mode under ``tests/data/bad``.

Every ``*.yaml`` file there starts with one ``# expect: LINE:COL: text`` line
per problem it contains (``text`` is a substring of the message). Files that
cannot carry a comment (binary, not UTF-8, empty) and inputs that are made on
the fly (a directory, a missing file, a file over 1 MiB) are described in
``expectations.toml``. Each case is checked through the loader and through
``baliza validate`` (exit 2, one ``FILE:LINE:COL: error: ...`` line per
problem, nothing on stdout), must take well under a second, and must not run
anything (some files try ``touch baliza-pwned-marker``).
"""

from __future__ import annotations

import re
import time
import tomllib
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import collect_errors
from baliza.rules.loader import MAX_FILE_BYTES

BAD = Path(__file__).parents[1] / "data" / "bad"
SIDECAR = BAD / "expectations.toml"
_EXPECT = re.compile(r"# expect: (\d+):(\d+): (.+)")
MARKER = "baliza-pwned-marker"

Expect = tuple[int, int, str]


def _parse(spec: str) -> Expect:
    m = _EXPECT.fullmatch("# expect: " + spec.strip())
    assert m, f"bad expectation {spec!r}"
    return int(m[1]), int(m[2]), m[3]


def _header(path: Path) -> list[Expect]:
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("# expect:"):
            break
        out.append(_parse(line[len("# expect:"):]))
    return out


def _sidecar() -> dict[str, dict[str, dict[str, str]]]:
    with SIDECAR.open("rb") as fh:
        return tomllib.load(fh)


def _file_cases() -> list[object]:
    side = _sidecar()["files"]
    cases = []
    for path in sorted(BAD.iterdir()):
        if path.name == SIDECAR.name:
            continue
        expects = [_parse(side[path.name]["expect"])] if path.name in side else _header(path)
        cases.append(pytest.param(path, expects, id=path.stem))
    return cases


def _make_directory(tmp: Path) -> Path:
    d = tmp / "rules.yaml"
    d.mkdir()
    return d


def _make_missing(tmp: Path) -> Path:
    return tmp / "no-such-table.yaml"


def _make_huge(tmp: Path) -> Path:
    p = tmp / "huge.yaml"
    line = "# " + "x" * 1021 + "\n"  # 1 KiB of harmless comment per line
    p.write_text("table: huge\n" + line * (MAX_FILE_BYTES // len(line) + 1), encoding="utf-8")
    assert p.stat().st_size > MAX_FILE_BYTES
    return p


GENERATORS: dict[str, Callable[[Path], Path]] = {
    "directory": _make_directory,
    "missing": _make_missing,
    "huge": _make_huge,
}


def _check(source: Path, expects: list[Expect], capsys: pytest.CaptureFixture[str]) -> None:
    assert expects, f"{source.name}: no '# expect:' header and no entry in expectations.toml"
    start = time.perf_counter()
    errors = collect_errors(str(source))
    elapsed = time.perf_counter() - start
    assert elapsed < 1.0, f"{source.name} took {elapsed:.2f} s"
    got = [(e.loc.line, e.loc.col) if e.loc else None for e in errors]
    assert got == [(line, col) for line, col, _ in expects], [str(e) for e in errors]
    for e, (_, _, text) in zip(errors, expects, strict=True):
        assert text in str(e)
        assert e.loc is not None and e.loc.file == str(source)

    start = time.perf_counter()
    rc = main(["validate", str(source)])
    elapsed = time.perf_counter() - start
    out = capsys.readouterr()
    assert rc == 2
    assert elapsed < 1.0
    assert out.out == ""
    lines = out.err.splitlines()
    assert len(lines) == len(expects), out.err
    for printed, (line, col, text) in zip(lines, expects, strict=True):
        assert printed.startswith(f"{source}:{line}:{col}: error: ")
        assert text in printed


@pytest.mark.parametrize(("path", "expects"), _file_cases())
def test_bad_file(path: Path, expects: list[Expect], tmp_path: Path,
                  monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # anything that would run 'touch MARKER' lands here
    _check(path, expects, capsys)
    assert not (tmp_path / MARKER).exists()
    assert not Path(MARKER).exists()


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_generated_bad_input(name: str, tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    expects = [_parse(_sidecar()["generated"][name]["expect"])]
    _check(GENERATORS[name](tmp_path), expects, capsys)


def test_sidecar_lists_only_existing_cases() -> None:
    side = _sidecar()
    assert set(side) == {"files", "generated"}
    for name in side["files"]:
        assert (BAD / name).is_file(), name
        assert not _header(BAD / name) if (BAD / name).suffix != ".yaml" else True
    assert set(side["generated"]) == set(GENERATORS)


def test_corpus_covers_the_failure_modes_of_issue_2() -> None:
    names = {p.stem for p in BAD.glob("*.yaml")}
    required = {
        "tag-python-object", "tag-str", "tag-custom", "alias-bomb", "duplicate-key",
        "duplicate-state", "duplicate-transition-id", "yaml11-bool-NO", "yaml11-octal",
        "yaml11-base60", "yaml11-exponent", "nonfinite-nan", "nonfinite-inf", "expr-too-long",
        "expr-too-deep", "expr-power-tower", "expr-huge-power", "expr-attribute",
        "expr-subscript", "expr-unknown-function", "expr-lambda", "expr-comprehension",
        "expr-fstring", "expr-dunder-import", "expr-dunder-class", "unknown-name",
        "bool-for-number", "number-for-bool", "transition-from-unknown",
        "transition-to-unknown", "no-initial-state", "two-initial-states", "final-outgoing",
        "assign-input", "assign-param", "unknown-key", "missing-required-key", "empty",
        "binary", "not-utf8", "multiple-problems",
    }
    assert required <= names, sorted(required - names)


def test_duplicate_transition_id_names_both_lines(bad_dir: Path) -> None:
    (err,) = collect_errors(str(bad_dir / "duplicate-transition-id.yaml"))
    assert err.loc is not None and err.loc.line == 21
    assert "first used at line 16" in err.message


def test_unknown_names_and_states_suggest_a_fix(bad_dir: Path) -> None:
    for name, hint in (("unknown-name", "did you mean 'SF1'?"),
                       ("unknown-name-case", "did you mean 'd_min'?"),
                       ("transition-from-unknown", "did you mean 'SEARCH'?"),
                       ("transition-to-unknown", "did you mean 'DONE'?"),
                       ("unknown-key", "did you mean 'initial'?")):
        (err,) = collect_errors(str(bad_dir / f"{name}.yaml"))
        assert hint in err.message, (name, err.message)
    (err,) = collect_errors(str(bad_dir / "unknown-key.yaml"))
    assert "allowed: complete, doc, final, initial, speed, steer, step" in err.message


def test_several_independent_problems_are_all_reported(bad_dir: Path) -> None:
    errors = collect_errors(str(bad_dir / "multiple-problems.yaml"))
    assert len(errors) == 5
    assert {type(e).__name__ for e in errors} == {"ExprError", "SemanticError"}
    assert errors == sorted(errors, key=lambda e: e.sort_key())


def test_alias_bomb_is_refused_without_expanding(bad_dir: Path) -> None:
    """Billion laughs: 9 levels of 9 aliases would be 9**9 strings if expanded."""
    text = (bad_dir / "alias-bomb.yaml").read_text(encoding="utf-8")
    assert text.count("*") >= 8 * 9
    tracemalloc.start()
    try:
        start = time.perf_counter()
        (err,) = collect_errors(str(bad_dir / "alias-bomb.yaml"))
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "anchor '&a' is not allowed" in err.message
    assert elapsed < 1.0
    assert peak < 8 * 2**20, f"peak {peak} bytes"


def test_an_alias_without_anchor_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "alias.yaml"
    p.write_text("table: mini\nsource: *x\n", encoding="utf-8")
    (err,) = collect_errors(str(p))
    assert err.loc is not None and err.loc.line == 2
    assert "alias" in err.message


@pytest.mark.parametrize("tag", [
    "!!python/object/apply:os.system",
    "!!python/object/new:os.system",
    "!!python/object/apply:subprocess.call",
])
def test_python_tags_never_run(tag: str, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    cmd = f'["touch {marker}"]' if "subprocess" not in tag else f'[["touch", "{marker}"]]'
    p = tmp_path / "evil.yaml"
    p.write_text(f"table: mini\nsource: {tag} {cmd}\n", encoding="utf-8")
    (err,) = collect_errors(str(p))
    assert err.loc is not None and (err.loc.line, err.loc.col) == (2, 9)
    assert f"tag '{tag}' is not allowed" in err.message
    assert not marker.exists()
