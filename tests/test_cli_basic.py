"""``baliza validate``, ``schema``, ``tables`` and ``diagram`` (verify/cli_basic.py)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from baliza.main import main
from baliza.rules import Table, bundled_tables

BAD = Path(__file__).parent / "data" / "bad"
_DIAG = re.compile(r"^(?P<file>.+?):(?P<line>\d+):(?P<col>\d+): error: (?P<msg>.+)$")


def baliza(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """The real command line, in a fresh interpreter."""
    return subprocess.run([sys.executable, "-m", "baliza", *args], capture_output=True,
                          text=True, timeout=60, cwd=cwd)


def test_validate_bundled_table_by_name_and_by_path() -> None:
    r = baliza("validate", "paper", bundled_tables()["paper"])
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["paper: ok", f"{bundled_tables()['paper']}: ok"]
    assert r.stderr == ""


def test_validate_bad_file_exits_2_with_file_line_col(tmp_path: Path) -> None:
    bad = BAD / "multiple-problems.yaml"
    r = baliza("validate", str(bad), cwd=tmp_path)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 5
    parsed = [_DIAG.match(line) for line in lines]
    assert all(parsed), lines
    assert [(m["file"], int(m["line"]), int(m["col"])) for m in parsed if m] == [
        (str(bad), 9, 21), (str(bad), 19, 40), (str(bad), 23, 9), (str(bad), 25, 14),
        (str(bad), 25, 19)]
    assert "unknown state 'DONNE' in 'to' (did you mean 'DONE'?)" in lines[2]


def test_validate_mixed_good_and_bad(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["validate", "-q", "paper", str(BAD / "unknown-name.yaml")])
    out = capsys.readouterr()
    assert rc == 2
    assert out.out == ""
    assert out.err == (f"{BAD / 'unknown-name.yaml'}:19:11: error: transitions[0](go).when: "
                       "unknown name 'SF2' (did you mean 'SF1'?)\n")


def test_validate_unknown_bundled_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "papr"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("papr:1:1: error: no such file or bundled table 'papr' "
                          "(did you mean 'paper'?)")


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate"]) == 2
    assert main([]) == 2
    assert main(["diagram", "paper", "--format", "png"]) == 2
    capsys.readouterr()


def test_schema_command_prints_valid_json() -> None:
    r = baliza("schema")
    assert r.returncode == 0
    data = json.loads(r.stdout)
    assert data["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert "transitions" in data["required"]


def test_tables_command(capsys: pytest.CaptureFixture[str], paper: Table) -> None:
    assert main(["tables"]) == 0
    out = capsys.readouterr().out
    assert re.search(rf"^paper\s+{len(paper.states)} states, {len(paper.transitions)} "
                     "transitions", out, re.M)


@pytest.mark.parametrize("fmt", ["mermaid", "dot"])
def test_diagram_has_every_transition_and_guard(
        fmt: str, paper: Table, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diagram", "paper", "--format", fmt]) == 0
    out = capsys.readouterr().out
    for t in paper.transitions:
        assert t.id in out
        assert str(t.guard) in out, (t.id, str(t.guard))
    assert "S2.stop: SR1 <= d_min + W" in out
    assert "2. S3.refuse: R < R_min" in out  # priority within PLAN


def test_mermaid_structure(paper: Table, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diagram", "paper"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "stateDiagram-v2"
    assert "    [*] --> SEARCH" in lines and "    PARKED --> [*]" in lines
    edges = [ln for ln in lines if re.match(r"^    \w+ --> \w+: ", ln)]
    assert len(edges) == len(paper.transitions)
    notes = [ln for ln in lines if ln.startswith("    note right of ")]
    assert len(notes) == len(paper.states)
    assert "    note right of ARC1: speed = -v_slow, steer = -atan(l / R)" in lines


def _dot_tokens(text: str) -> list[str]:
    """A tiny DOT lexer: quoted strings, ids, arrows and punctuation; fails on junk."""
    token = re.compile(r'\s*("(?:[^"\\]|\\.)*"|->|[A-Za-z_][A-Za-z0-9_]*|[0-9.]+|[{}\[\];,=])')
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = token.match(text, pos)
        assert m, f"unexpected DOT text at {pos}: {text[pos:pos + 30]!r}"
        out.append(m.group(1))
        pos = m.end()
    return out


def test_dot_parses(paper: Table, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diagram", "paper", "--format", "dot"]) == 0
    text = capsys.readouterr().out
    tokens = _dot_tokens(text)
    assert tokens[:3] == ["digraph", '"paper"', "{"] and tokens[-1] == "}"
    depth = 0
    for t in tokens:
        depth += (t == "{") - (t == "}")
        assert depth >= 0
    assert depth == 0
    assert tokens.count("[") == tokens.count("]")
    # statements: one edge per transition (plus the start arrow), one node per state
    stmts = [s.strip() for s in text.strip().splitlines()[1:-1]]
    edges = [s for s in stmts if re.match(r'^"\w+" -> "\w+" \[label=".*"\];$', s)]
    assert len(edges) == len(paper.transitions)
    pairs = [tuple(re.findall(r'"(\w+)" -> "(\w+)"', e)[0]) for e in edges]
    assert pairs == [(t.source, t.target) for t in paper.transitions]
    nodes = [s for s in stmts if re.match(r'^"\w+" \[label=', s)]
    assert len(nodes) == len(paper.states)
    assert '__start -> "SEARCH";' in stmts
    assert '"PARKED" [label="PARKED\\nspeed = 0\\nsteer = 0", peripheries=2];' in stmts


def test_internal_error_exits_4_never_1(monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A crash of baliza is exit 4 with one line naming it, not 1 ("the table is wrong")."""
    from baliza.commands import tables

    def boom(args: object) -> int:
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(tables, "cmd_tables", boom)
    assert main(["tables"]) == 4
    err = capsys.readouterr().err
    assert "baliza tables: internal error: ZeroDivisionError: float division by zero" in err
    assert "Traceback" not in err
    assert main(["--debug", "tables"]) == 4
    assert "Traceback" in capsys.readouterr().err


def test_every_option_says_its_default() -> None:
    """``--help`` of every command states each option's default (flags excepted)."""
    import argparse

    from baliza.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, command in sub.choices.items():
        for action in command._actions:
            if not action.option_strings or isinstance(action, argparse._HelpAction):
                continue
            if action.nargs != 0 and "default" not in (action.help or ""):
                missing.append(f"{name} {action.option_strings[-1]}")
    assert not missing, missing
