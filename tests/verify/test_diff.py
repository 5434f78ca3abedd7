"""``baliza diff``: equal tables are proved equal, every seeded change is found at its
line, every witness replays on both reference engines, and the command keeps the
exit-code contract.

The analyses of ``check`` are memoised for the module by the table (file and
model): they are a deterministic function of it and the options.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from baliza.fsm.engine import ControllerError, TableController
from baliza.main import main
from baliza.rules import bundled_tables, load_text
from baliza.rules.errors import RuleErrors
from baliza.rules.model import Table
from baliza.rules.mutate import mutants
from baliza.verify import checks
from baliza.verify.diff import diff_tables, load_side
from baliza.verify.diff import verdicts as diff_verdicts
from baliza.verify.diff.model import REACHABLE, UNREACHABLE, DiffReport
from baliza.verify.diff.render import schema, to_json_data, to_sarif_data, to_text
from baliza.verify.diff.source import Side
from baliza.verify.results import Result, Verdict
from baliza.verify.solver.analysis import Analysis
from baliza.verify.solver.options import Options

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
DEFECTS = sorted((DATA / "defects").glob("*.yaml"))
PAPER = Path(bundled_tables()["paper"])
#: as the other verification tests (tests/verify/conftest.py): deterministic, smaller
RLIMIT = 3_000_000
OPTS = Options(rlimit=RLIMIT)

_MEMO: dict[tuple[str, str, Options], tuple[list[Result], Analysis]] = {}
_real_check_analysis = checks.check_analysis


def memo_checker(table: Table, options: Options) -> tuple[list[Result], Analysis]:
    key = (table.file, repr(table), options)
    if key not in _MEMO:
        _MEMO[key] = _real_check_analysis(table, options)
    results, an = _MEMO[key]
    return list(results), an


@pytest.fixture
def memo_checks(monkeypatch: pytest.MonkeyPatch) -> None:
    """The command line shares the memoised analyses."""
    monkeypatch.setattr(diff_verdicts, "check_analysis", memo_checker)


def _diff(old: str | Side, new: str | Side, **kw: Any) -> DiffReport:
    a = old if isinstance(old, Side) else load_side(old)
    b = new if isinstance(new, Side) else load_side(new)
    return diff_tables(a, b, kw.pop("options", OPTS), checker=memo_checker, **kw)


def _side_of_text(text: str, name: str) -> Side:
    from baliza.rules.yamlnode import parse_yaml

    return Side(name, load_text(text, name), text, name, None, name, parse_yaml(text, name))


# ------------------------------------------------------------------ replay, independently
def _tick(table: Table, state: str, regs: dict[str, float], inputs: dict[str, Any]
          ) -> dict[str, Any]:
    """One tick of a fresh reference engine (not the diff's cached one)."""
    c = TableController(table, record=False)
    c.restore(state, regs)
    x = {i.name: math.nan if inputs.get(i.name) is None else float(inputs[i.name])
         for i in table.inputs}
    try:
        r = c.step(x)
    except ControllerError as exc:
        return {"error": str(exc)}
    return {"error": None, "transition": r.transition, "state": r.state,
            "registers": dict(r.registers), "outputs": {"speed": r.speed, "steer": r.steer}}


def assert_witnesses_replay(report: DiffReport, old: Table, new: Table) -> int:
    """Every replayed difference really differs on fresh engines; returns how many."""
    back = {s.name: s.name for s in old.states}
    n = 0
    for d in report.differences:
        if d.verdict is not Verdict.VIOLATED or d.witness is None:
            continue
        w = d.witness
        a = _tick(old, w["state"], w["registers"]["old"], w["inputs"])
        b = _tick(new, w["new_state"], w["registers"]["new"], w["inputs"])
        if d.kind == "error":
            assert (a["error"] is None) != (b["error"] is None), d.id
        else:
            assert a["error"] is None and b["error"] is None, d.id
            if d.kind == "fires":
                assert (a["transition"], b["transition"]) == (d.old_transition,
                                                              d.new_transition), d.id
                assert a["transition"] != b["transition"] or a["transition"] is None, d.id
            elif d.kind == "target":
                assert back.get(a["state"]) != b["state"], d.id
            elif d.kind == "register":
                assert a["registers"][d.item] != b["registers"][d.item], d.id
            else:
                assert a["outputs"][d.item] != b["outputs"][d.item], d.id
        n += 1
    return n


# ------------------------------------------------------------------ equal tables
def _reformatted(text: str) -> str:
    """``paper`` with comments, a changed ``doc``, reordered keys and sections, flow
    mappings as blocks and redundant brackets: the same table."""
    out = text.replace("doc: >-\n", "doc: >-\n  Reformatted copy, same rules.\n", 1)
    out = out.replace("    set: {x_gap: odometer}\n", "    set:\n      x_gap: odometer   # ok\n")
    out = out.replace("    when: SF1 > d_min + W\n", "    when: (SF1) > (d_min + W)\n")
    out = re.sub(r"(    speed: .*\n)(    steer: .*\n)", r"\2\1", out)  # steer before speed
    out = re.sub(r"(    from: .*\n)(    to: .*\n)", r"\2\1", out)  # to before from
    out = re.sub(r'(    step: ")', r'    # a comment\n\1', out)
    # the invariants section before the transitions section
    inv = out[out.index("invariants:\n"):out.index("acceptance:\n")]
    out = out.replace(inv, "").replace("transitions:\n", inv + "transitions:\n", 1)
    # the final state first among the states, SF1 last among the inputs
    parked = out[out.index("  PARKED:\n"):out.index("invariants:\n")]
    out = out.replace(parked, "").replace("states:\n", "states:\n" + parked, 1)
    sf1 = out[out.index("  SF1: {"):out.index("  SF2: {")]
    out = out.replace(sf1, "", 1).replace("  SR3: {", sf1 + "  SR3: {", 1)
    return "# reformatted\n" + out


def test_paper_is_proved_equal_to_itself() -> None:
    r = _diff("paper", "paper")
    assert r.exit_code == 0 and r.verdict == "equal"
    assert not r.changes and not r.differences and r.verdicts == []
    assert r.states and all(s.verdict is Verdict.PROVED and s.reach_proved for s in r.states)
    assert r.equivalence.verdict is Verdict.PROVED


def test_a_reformatted_copy_is_proved_equal(tmp_path: Path) -> None:
    text = _reformatted(PAPER.read_text(encoding="utf-8"))
    assert text != PAPER.read_text(encoding="utf-8")
    path = tmp_path / "reformatted.yaml"
    path.write_text(text, encoding="utf-8")
    r = _diff("paper", str(path))
    assert not r.changes, [c.message for c in r.changes]
    assert r.exit_code == 0, to_text(r)


def test_renamed_and_moved_rules_are_paired_and_proved_equal() -> None:
    """A transition renamed, a state renamed and two disjoint transitions swapped:
    reported as renamed and moved, and the behaviour is proved the same."""
    text = PAPER.read_text(encoding="utf-8")
    go = text[text.index("  - id: S3.go\n"):text.index("  - id: S3.refuse\n")]
    refuse = text[text.index("  - id: S3.refuse\n"):text.index("  - id: S3.at-M\n")]
    new = text.replace(go + refuse, refuse + go.replace("id: S3.go", "id: S3.start"))
    new = new.replace("start: S3.go", "start: S3.start").replace("CENTRE", "CENTER")
    r = _diff("paper", _side_of_text(new, "<renamed>"))
    what = {(c.section, c.name, c.what) for c in r.changes}
    assert ("transitions", "S3.go", "renamed") in what
    assert ("states", "CENTRE", "renamed") in what
    assert ("transitions", "S3.refuse", "moved") in what
    assert ("transitions", "S3.start", "moved") in what
    assert not r.differences and r.exit_code == 0, to_text(r)


# ------------------------------------------------------------------ paper -> corrected
@pytest.fixture(scope="module")
def corrected(tmp_path_factory: pytest.TempPathFactory) -> tuple[DiffReport, Path]:
    plot = tmp_path_factory.mktemp("diff") / "map.png"
    d = tuple(float(x) for x in (39.0, 65.0, 90.0))
    p = tuple(float(x) for x in (700.0, 800.0, 900.0, 960.0))
    return _diff("paper", "corrected", closed_loop=(d, p), plot=str(plot)), plot


def test_paper_corrected_lists_the_changed_guards_and_plans(
        corrected: tuple[DiffReport, Path]) -> None:
    r, _ = corrected
    assert r.exit_code == 1 and r.verdict == "different"
    edits = {c.name for c in r.changes}
    assert {"S3.at-M.when", "S2.stop.set.R", "S2.stop.set.d", "S4.near-rear",
            "S4.parallel"} <= edits
    by = {(d.state, d.kind) for d in r.differences if d.verdict is Verdict.VIOLATED}
    assert {("POSITION", "register"), ("ARC1", "fires"), ("ARC2", "fires")} <= by
    guard = next(d for d in r.differences if d.state == "ARC1" and d.kind == "fires")
    assert guard.new_loc is not None and guard.old_loc is not None
    assert (guard.new_loc.line, guard.old_loc.line) == (158, 142)  # the two S3.at-M guards
    assert guard.witness is not None and guard.witness["inputs"]
    plan = next(d for d in r.differences if d.item == "R")
    assert plan.new_loc is not None and plan.new_loc.line == 142  # R := ... over q
    assert any(d.reach == REACHABLE and d.trace for d in r.differences)
    assert r.equivalence.verdict is Verdict.VIOLATED
    assert r.verdicts and any(v.id.startswith("guard.overlap.ARC2") for v in r.verdicts)


def test_paper_corrected_witnesses_replay(corrected: tuple[DiffReport, Path]) -> None:
    r, _ = corrected
    old, new = load_side("paper").table, load_side("corrected").table
    assert assert_witnesses_replay(r, old, new) >= 10
    for d in r.differences:  # reachable ones: from the initial states, on fresh engines
        if d.reach != REACHABLE or not d.trace:
            continue
        ca, cb = TableController(old, record=False), TableController(new, record=False)
        for row in d.trace:
            x = {k: math.nan if v is None else v for k, v in row["inputs"].items()}
            a = ca.step({i.name: x[i.name] for i in old.inputs})
            b = cb.step({i.name: x[i.name] for i in new.inputs})
        assert (a.transition, a.state, a.speed, a.steer) != (b.transition, b.state, b.speed,
                                                             b.steer) or \
            a.registers.get(d.item) != b.registers.get(d.item)


def test_paper_corrected_closed_loop_map(corrected: tuple[DiffReport, Path]) -> None:
    r, plot = corrected
    cl = r.closed_loop
    assert cl is not None and cl.cells == 12 and cl.changed > 0
    assert plot.is_file() and plot.stat().st_size > 1000
    kinds = {(c.old, c.new) for c in cl.changes}
    assert ("parked-short", "parked-ok") in kinds
    for c in cl.changes:
        assert c.representative in c.cells
        assert c.old_command.startswith("baliza sim paper --d ")
        assert c.new_command.startswith("baliza sim corrected --d ")


def test_paper_corrected_json_and_sarif(corrected: tuple[DiffReport, Path]) -> None:
    r, _ = corrected
    doc = json.loads(json.dumps(to_json_data(r), allow_nan=False))
    jsonschema.validate(doc, schema())
    assert doc["verdict"] == "different" and doc["exit_code"] == 1
    sarif = to_sarif_data(r)
    res = sarif["runs"][0]["results"]
    guard = next(x for x in res if x["partialFingerprints"]["balizaDiffId"].startswith(
        "ARC1.fires."))
    here = guard["locations"][0]["physicalLocation"]
    assert here["artifactLocation"]["uri"].endswith("corrected.yaml")
    assert here["region"]["startLine"] == 158
    rel = guard["relatedLocations"][0]["physicalLocation"]
    assert rel["artifactLocation"]["uri"].endswith("paper.yaml")
    assert rel["region"]["startLine"] == 142
    text = to_text(r)
    assert "-- verdict: DIFFERENT (exit 1)" in text and "baliza sim corrected" in text


# ------------------------------------------------------------------ seeded defects
def _changed_lines(old_text: str, new_text: str) -> tuple[set[int], set[int]]:
    """Lines (1-based) of OLD and of NEW that a textual diff changes (comments and
    the ``table:`` id left out)."""
    a, b = old_text.splitlines(), new_text.splitlines()
    old_lines, new_lines = set(), set()
    for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(None, a, b,
                                                       autojunk=False).get_opcodes():
        if tag == "equal":
            continue
        old_lines |= {i + 1 for i in range(i1, i2) if a[i].strip() and
                      not a[i].lstrip().startswith(("#", "table:"))}
        new_lines |= {j + 1 for j in range(j1, j2) if b[j].strip() and
                      not b[j].lstrip().startswith(("#", "table:"))}
    return old_lines, new_lines


def _base_of(path: Path) -> Path:
    """The bundled table a defect was seeded in: the one it differs least from."""
    text = path.read_text(encoding="utf-8")

    def distance(base: Path) -> int:
        a, b = base.read_text(encoding="utf-8").splitlines(), text.splitlines()
        return sum(1 for line in difflib.unified_diff(a, b, lineterm="", n=0)
                   if line[:1] in "+-" and not line.startswith(("+++", "---")))

    return min((Path(p) for p in bundled_tables().values()), key=distance)


#: defects that change no behaviour (a declaration, an unreachable state, properties;
#: overlap_point: at R = R_min both guards of PLAN hold, and S3.go, first, fires in both)
NO_BEHAVIOUR = {"complete_gap", "unreachable", "vacuous_invariant", "violated_invariant",
                "overlap_point"}


@pytest.mark.parametrize("path", DEFECTS, ids=lambda p: p.stem)
def test_each_seeded_defect_is_found_at_its_line(path: Path) -> None:
    base = _base_of(path)
    assert base == PAPER
    old_lines, new_lines = _changed_lines(base.read_text(encoding="utf-8"),
                                          path.read_text(encoding="utf-8"))
    r = _diff(str(base), str(path), verdicts=False, reachable=False)

    def at_change(old_loc: Any, new_loc: Any) -> bool:
        return (new_loc is not None and new_loc.file == str(path)
                and new_loc.line in new_lines) or \
            (old_loc is not None and old_loc.line in old_lines)

    hits = [c for c in r.changes if at_change(c.old_loc, c.new_loc)]
    assert hits, (path.name, new_lines, [(c.message, c.new_loc) for c in r.changes])
    found = [d for d in r.differences if d.verdict is Verdict.VIOLATED]
    if path.stem in NO_BEHAVIOUR:
        assert not found, [d.id for d in found]
        assert all(s.verdict is Verdict.PROVED for s in r.states)
    else:
        assert any(at_change(d.old_loc, d.new_loc) for d in found), \
            (path.name, new_lines, old_lines, [(d.id, d.new_loc, d.old_loc) for d in found])
        assert assert_witnesses_replay(r, load_side(str(base)).table,
                                       load_side(str(path)).table) == len(found)


def test_a_seeded_defect_is_reachable_in_lockstep() -> None:
    r = _diff("paper", str(DATA / "defects" / "dead_guard.yaml"), verdicts=False)
    assert r.exit_code == 1
    hit = next(d for d in r.differences if d.reach == REACHABLE)
    assert hit.state == "ARC2" and hit.trace is not None and len(hit.trace) >= 5


def test_an_unreachable_added_state_is_no_behavioural_difference() -> None:
    r = _diff("paper", str(DATA / "defects" / "unreachable.yaml"))
    assert r.exit_code == 0, to_text(r)
    assert {c.name for c in r.changes if c.what == "added"} >= {"ORPHAN", "orphan-done"}
    assert any(v.id == "reach.ORPHAN" for v in r.verdicts or [])
    strict = _diff("paper", str(DATA / "defects" / "unreachable.yaml"), strict=True)
    assert strict.exit_code == 1


def test_a_guard_changed_in_an_unreachable_corner() -> None:
    path = DATA / "diff" / "paper-corner.yaml"
    r = _diff("paper", str(path), verdicts=False)
    local = [d for d in r.differences if d.verdict is Verdict.VIOLATED]
    assert local and all(d.state == "ARC1" for d in local)
    assert all(d.reach == UNREACHABLE for d in local), [(d.id, d.reach) for d in local]
    assert any(d.new_loc is not None and d.new_loc.line == 145 for d in local)
    assert r.equivalence.verdict is Verdict.PROVED and r.exit_code == 0
    assert "unreachable (proved)" in to_text(r)


# ------------------------------------------------------------------ property: mutants
def _mutant_sides(n: int, seed: int) -> Iterator[tuple[str, Side]]:
    text = PAPER.read_text(encoding="utf-8")
    for m in mutants(text, n=n, seed=seed):
        try:
            yield m.description, _side_of_text(m.text, f"<mutant {m.description}>")
        except RuleErrors:
            continue


def test_every_witness_of_a_mutant_replays() -> None:
    """A seeded sample of ``rules.mutate`` mutants of ``paper``: every difference the
    diff reports replays on fresh reference engines of both tables, fed the witness
    inputs from the witness registers."""
    old = load_side("paper")
    total = 0
    seen = 0
    for _desc, side in _mutant_sides(16, seed=7):
        r = diff_tables(old, side, OPTS, verdicts=False, reachable=False)
        total += assert_witnesses_replay(r, old.table, side.table)
        seen += 1
    assert seen >= 10 and total >= 10


# ------------------------------------------------------------------ the command
def test_cli_equal_json_validates(capsys: pytest.CaptureFixture[str],
                                  memo_checks: None) -> None:
    assert main(["diff", "paper", "paper", "--format", "json", "--rlimit", str(RLIMIT)]) == 0
    doc = json.loads(capsys.readouterr().out)
    jsonschema.validate(doc, schema())
    assert doc["verdict"] == "equal"


def test_cli_sarif_points_at_new_lines(capsys: pytest.CaptureFixture[str],
                                       memo_checks: None) -> None:
    path = DATA / "defects" / "shadowed.yaml"
    code = main(["diff", "paper", str(path), "--format", "sarif", "--rlimit", str(RLIMIT)])
    assert code == 1
    doc = json.loads(capsys.readouterr().out)
    res = doc["runs"][0]["results"]
    beh = [x for x in res if x["ruleId"].startswith("diff.behaviour.")]
    assert beh and all(x["locations"][0]["physicalLocation"]["artifactLocation"]["uri"]
                       .endswith("shadowed.yaml") for x in beh)
    assert any(x["locations"][0]["physicalLocation"]["region"]["startLine"] == 114
               for x in beh)
    assert all(x["relatedLocations"][0]["physicalLocation"]["artifactLocation"]["uri"]
               .endswith("paper.yaml") for x in beh if "relatedLocations" in x)


def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER.read_text(encoding="utf-8").replace("when: R >= R_min",
                                                             "when: R >= Rmin"), "utf-8")
    assert main(["diff", "paper", str(bad)]) == 2
    err = capsys.readouterr().err
    assert re.search(rf"{re.escape(str(bad))}:\d+:\d+: error: .*Rmin", err)
    assert main(["diff", "paper", "no-such-table"]) == 2
    assert main(["diff", "paper", "paper", "--plot", str(tmp_path / "m.png")]) == 2
    assert "--closed-loop" in capsys.readouterr().err
    assert main(["diff", "paper", "paper", "--closed-loop", "--grid", "3y4"]) == 2


def _git(cwd: Path, *args: str) -> None:
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.invalid", *args],
                   cwd=cwd, check=True, capture_output=True)


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_cli_git_revisions(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                           capsys: pytest.CaptureFixture[str], memo_checks: None) -> None:
    _git(tmp_path, "init", "-q")
    table = tmp_path / "t.yaml"
    text = PAPER.read_text(encoding="utf-8")
    table.write_text(text, "utf-8")
    _git(tmp_path, "add", "t.yaml")
    _git(tmp_path, "commit", "-qm", "paper")
    table.write_text(text.replace("    when: SR3 <= s\n", "    when: SR3 <= s / 2\n"), "utf-8")
    monkeypatch.chdir(tmp_path)
    code = main(["diff", "HEAD:t.yaml", "t.yaml", "--no-verdicts", "--rlimit", str(RLIMIT),
                 "--format", "json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 1, doc["equivalence"]
    assert doc["old"]["revision"] == "HEAD" and doc["old"]["file"] == "HEAD:t.yaml"
    hit = next(d for d in doc["differences"] if d["state"] == "ARC2" and d["kind"] == "fires")
    assert hit["old_location"]["file"] == "HEAD:t.yaml"
    assert hit["new_location"] == {"file": "t.yaml", "line": 147, "column": 11}
    out = tmp_path / "diff.sarif"
    assert main(["diff", "HEAD:t.yaml", "t.yaml", "--no-verdicts", "--rlimit", str(RLIMIT),
                 "--format", "sarif", "-o", str(out)]) == 1
    res = json.loads(out.read_text("utf-8"))["runs"][0]["results"]
    beh = next(x for x in res if x["ruleId"] == "diff.behaviour.fires")
    assert beh["locations"][0]["physicalLocation"]["artifactLocation"]["uri"] == "t.yaml"
    rel = beh["relatedLocations"][0]
    assert rel["physicalLocation"]["artifactLocation"]["uri"] == "t.yaml"
    assert rel["properties"] == {"revision": "HEAD"}
    # errors: a revision that does not exist, a bad table at a revision
    assert main(["diff", "HEAD~5:t.yaml", "t.yaml"]) == 2
    assert "git show HEAD~5:t.yaml failed" in capsys.readouterr().err
    table.write_text(text.replace("when: R >= R_min", "when: R >= Rmin"), "utf-8")
    _git(tmp_path, "commit", "-qam", "typo")
    assert main(["diff", "HEAD:t.yaml", "paper"]) == 2
    assert re.search(r"HEAD:t\.yaml:\d+:\d+: error: .*Rmin", capsys.readouterr().err)
    assert main(["diff", "-x:t.yaml", "paper"]) == 2


def test_another_initial_state_diverges_on_the_first_tick() -> None:
    text = PAPER.read_text(encoding="utf-8")
    new = text.replace("    initial: true\n", "", 1).replace(
        "  MEASURE:\n", "  MEASURE:\n    initial: true\n", 1)
    r = _diff("paper", _side_of_text(new, "<initial>"), verdicts=False)
    assert {(c.name, c.what) for c in r.changes} == {("SEARCH.initial", "changed"),
                                                       ("MEASURE.initial", "changed")}
    assert r.exit_code == 1 and r.equivalence.verdict is Verdict.VIOLATED
    first = next(d for d in r.differences if d.reach == REACHABLE)
    assert first.trace is not None and len(first.trace) == 1
    assert "SEARCH (OLD) / MEASURE (NEW)" in to_text(r)


def test_cli_closed_loop_grid_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       memo_checks: None) -> None:
    plot = tmp_path / "map.png"
    code = main(["diff", "paper", str(DATA / "defects" / "no_rmin_check.yaml"),
                 "--rlimit", str(RLIMIT), "--closed-loop", "--d", "39:90:2",
                 "--p", "690:760:3", "--plot", str(plot), "--ascii"])
    out = capsys.readouterr().out
    assert code == 1 and plot.is_file()
    assert "Closed loop (2 d x 3 p = 6 cells" in out
    assert "refused -> collision" in out and "baliza sim" in out
    assert "-- verdict: DIFFERENT (exit 1)" in out


def test_declarations_with_their_values_in_both() -> None:
    text = PAPER.read_text(encoding="utf-8")
    new = text.replace("  W: 260 ", "  W: 250 ", 1).replace(
        "  SR3: {range: [20, 4000]", "  SR3: {range: [30, 4000]", 1).replace(
        "  p: {init: 0, range: [0, 2000000]", "  p: {init: 0, range: [0, 3000000]", 1)
    r = _diff("paper", _side_of_text(new, "<decl>"), verdicts=False, reachable=False)
    got = {(c.section, c.name): (c.old, c.new) for c in r.changes}
    assert got[("vehicle", "W")] == ("260 mm", "250 mm")
    assert got[("params", "d_min")] == ("0.15 * W = 39", "0.15 * W = 37.5")
    assert got[("derived", "p_min")][0].endswith("= 688.4389956")
    assert got[("inputs", "SR3")] == ("[20, 4000] mm", "[30, 4000] mm")
    assert got[("registers", "p")] == ("init 0, range [0, 2000000] mm",
                                       "init 0, range [0, 3000000] mm")
    assert ("derived", "R_min") not in got  # l / tan(theta_max) does not read W
    assert any(d.verdict is Verdict.VIOLATED for d in r.differences)  # d_min + W moved
