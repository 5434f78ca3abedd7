"""The staged loader: YAML reader, schema, model builder, semantic checks, shipped tables."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import jsonschema
import pytest
from ruamel.yaml import YAML

from baliza import rules
from baliza.main import main
from baliza.rules import RuleErrors, Table, collect_errors, load, load_text
from baliza.rules.errors import FileError, Loc, RuleError, SchemaError, YamlError, did_you_mean
from baliza.rules.loader import build_table, read_source, resolve_source, validate_table
from baliza.rules.schema import check_schema, table_schema
from baliza.rules.yamlnode import MapNode, ScalarNode, SeqNode, parse_yaml, resolve_plain, to_plain

MINI = """table: mini
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg}
params:
  d_min: 0.15 * W
inputs:
  SF1: {range: [20, 4000], unit: mm}
registers: {p: 0}
outputs:
  speed: {range: [-200, 200]}
  steer: {range: [-30 deg, 30 deg]}
states:
  SEARCH: {initial: true, speed: 100, steer: 0}
  DONE: {final: true, speed: 0, steer: 0}
transitions:
  - id: go
    from: SEARCH
    to: DONE
    when: SF1 > d_min + W
    set: {p: SF1}
"""


def errors_of(text: str) -> list[RuleError]:
    with pytest.raises(RuleErrors) as info:
        load_text(text, "m.yaml")
    return info.value.errors


def one_error(text: str) -> RuleError:
    errs = errors_of(text)
    assert len(errs) == 1, [str(e) for e in errs]
    return errs[0]


# ------------------------------------------------------------------ shipped tables


@pytest.mark.parametrize("name", sorted(rules.bundled_tables()))
def test_every_bundled_table_loads(name: str) -> None:
    path = rules.bundled_tables()[name]
    table = load(name)
    assert Path(table.file).resolve() == Path(path).resolve()
    assert sum(s.initial for s in table.states) == 1
    assert any(s.final for s in table.states)
    assert collect_errors(path) == []
    assert [t.id for t in load(path).transitions] == [t.id for t in table.transitions]
    ids = [t.id for t in table.transitions]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("name", sorted(rules.bundled_tables()))
def test_json_schema_accepts_shipped_tables_directly(name: str) -> None:
    """An independent reader (ruamel safe load) + jsonschema, no baliza code in between."""
    text = Path(rules.bundled_tables()[name]).read_text(encoding="utf-8")
    data = YAML(typ="safe", pure=True).load(io.StringIO(text))
    jsonschema.Draft202012Validator.check_schema(table_schema())
    jsonschema.validate(data, table_schema(), cls=jsonschema.Draft202012Validator)
    assert to_plain(parse_yaml(text, name)) == data


def test_paper_table_shape(paper: Table) -> None:
    assert paper.id == "paper"
    assert [s.name for s in paper.states] == [
        "SEARCH", "MEASURE", "POSITION", "PLAN", "ARC1", "ARC2", "CENTRE", "PARKED"]
    assert paper.initial.name == "SEARCH"
    assert [t.id for t in paper.outgoing("MEASURE")] == ["S1.gap-short", "S1.gap-found"]
    s2 = paper.transition("S2.stop")
    assert [a.register for a in s2.assignments] == ["d", "R", "phi0"]
    assert str(s2.assignments[1].expr) == "((W + d) ** 2 + p ** 2) / (4 * (W + d))"
    assert paper.input("heading").hi == pytest.approx(3.14159265)
    assert paper.output("steer").hi == pytest.approx(0.5235988)
    assert paper.register("d").lo == -130.0
    assert s2.guard_loc.line == s2.loc.line + 3


def test_baliza_schema_prints_the_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema"]) == 0
    data = json.loads(capsys.readouterr().out)
    jsonschema.Draft202012Validator.check_schema(data)
    assert data == table_schema()


# ------------------------------------------------------------------ stages one by one


def test_stages_individually() -> None:
    root = parse_yaml(MINI, "m.yaml")
    assert isinstance(root, MapNode)
    assert [k.value for k, _ in root.items][:3] == ["table", "vehicle", "params"]
    assert check_schema(root) == []
    table, errors = build_table(root, "m.yaml")
    assert errors == []
    assert table.constants["d_min"] == pytest.approx(39.0)
    assert validate_table(table, root) == []
    assert validate_table(table) == []


def test_schema_stage_reports_every_violation() -> None:
    text = MINI.replace("table: mini\n", "").replace("{initial: true,", "{intial: true,")
    text = text.replace("    when: SF1 > d_min + W\n", "")
    errs = check_schema(parse_yaml(text, "m.yaml"))
    got = sorted((e.loc.line if e.loc else 0, e.message.split(";")[0]) for e in errs)
    assert got == [(1, "missing required key 'table'"),
                   (11, "unknown key 'intial' (did you mean 'initial'?)"),
                   (14, "missing required key 'when'")]
    assert all(isinstance(e, SchemaError) for e in errs)


def test_build_stage_keeps_going_after_a_bad_expression() -> None:
    root = parse_yaml(MINI.replace("speed: 100", "speed: nope").replace("p: SF1", "p: SF2"),
                      "m.yaml")
    table, errors = build_table(root, "m.yaml")
    assert [e.message for e in errors] == ["unknown name 'nope'",
                                          "unknown name 'SF2' (did you mean 'SF1'?)"]
    assert len(table.transitions) == 1  # the placeholder keeps the element


def test_validate_stage_on_a_built_table() -> None:
    root = parse_yaml(MINI.replace("    to: DONE", "    to: NOWHERE"), "m.yaml")
    table, errors = build_table(root, "m.yaml")
    assert errors == []
    (err,) = validate_table(table, root)
    assert err.loc == Loc("m.yaml", 17, 9)
    (err,) = validate_table(table)  # without the node tree: the transition's own line
    assert err.loc == Loc("m.yaml", 15, 5)


# ------------------------------------------------------------------ YAML reader


@pytest.mark.parametrize(("raw", "value"), [
    ("12", 12), ("-3", -3), ("0", 0), ("2.5", 2.5), (".5", 0.5), ("1.0e+3", 1000.0),
    ("true", True), ("True", True), ("FALSE", False), ("null", None), ("~", None), ("", None),
    ("tRUE", "tRUE"), ("nULL", "nULL"), ("yEs", "yEs"), ("30 deg", "30 deg"), ("SEARCH", "SEARCH"),
])
def test_resolve_plain_core_schema(raw: str, value: object) -> None:
    got = resolve_plain(raw, Loc("f", 1, 1))
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize(("raw", "message"), [
    ("NO", "'NO' is a boolean in YAML 1.1"), ("yes", "boolean in YAML 1.1"), ("Off", "1.1"),
    ("y", "boolean"), ("N", "boolean"), ("010", "leading zero: YAML 1.1 reads it as octal (8)"),
    ("-007", "leading zero"), ("12:30", "base-60"), ("1:02:03", "base-60"),
    ("1e3", "e.g. 1.0e+3"), ("1.5e3", "signed exponent"), ("0x1F", "write numbers in decimal"),
    ("0o17", "decimal"), (".nan", "not a finite number"), (".inf", "not a finite number"),
    ("-.Inf", "not a finite number"), ("1" * 31, "integer too large"),
])
def test_resolve_plain_refuses_yaml11_traps(raw: str, message: str) -> None:
    with pytest.raises(YamlError, match=re.escape(message)):
        resolve_plain(raw, Loc("f", 1, 1))


@pytest.mark.parametrize("text", ["on: 1\n", "{on: 1}\n", "a: {n: 1}\n", "a:\n  Y: 1\n",
                                  "- {off: 2}\n"])
def test_trap_keys_block_and_flow(text: str) -> None:
    with pytest.raises(YamlError) as info:
        parse_yaml(text, "k.yaml")
    assert info.value.message.startswith("key '")
    assert "in YAML 1.1" in info.value.message and "to use it as a name" in info.value.message
    assert "write true or false" not in info.value.message


def test_trap_key_message_position_and_quoted_key_is_fine() -> None:
    with pytest.raises(YamlError) as info:
        parse_yaml("registers: {p: 0, n: 0}\n", "k.yaml")
    assert info.value.loc == Loc("k.yaml", 1, 19)
    assert "boolean false" in info.value.message
    root = parse_yaml("registers: {p: 0, 'n': 0, \"on\": 1}\n", "k.yaml")
    assert to_plain(root) == {"registers": {"p": 0, "n": 0, "on": 1}}


def test_trap_key_as_register_loads_when_quoted() -> None:
    table = load_text(MINI.replace("registers: {p: 0}", "registers: {p: 0, 'n': 0}")
                      .replace("set: {p: SF1}", "set: {p: SF1, 'n': n + 1}"), "m.yaml")
    assert [a.register for a in table.transitions[0].assignments] == ["p", "n"]


def test_non_name_keys() -> None:
    for text, shown in (("true: 1\n", "'true'"), ("5: 1\n", "'5'"), ("null: 1\n", "'null'")):
        with pytest.raises(YamlError, match=f"mapping key {shown} is not a name"):
            parse_yaml(text, "k.yaml")
    with pytest.raises(YamlError, match="mapping keys must be plain names"):
        parse_yaml("? [a, b]\n: 1\n", "k.yaml")


def test_duplicate_key_names_both_lines() -> None:
    with pytest.raises(YamlError) as info:
        parse_yaml("a: 1\nb:\n  c: 1\n  c: 2\n", "d.yaml")
    assert info.value.loc == Loc("d.yaml", 4, 3)
    assert info.value.message == "duplicate key 'c' (first defined at line 3)"
    assert to_plain(parse_yaml("a: {c: 1}\nb: {c: 2}\n", "d.yaml"))  # same key, other maps


def test_nesting_and_node_limits() -> None:
    with pytest.raises(YamlError, match="nested deeper than 40 levels"):
        parse_yaml("a: " + "[" * 41 + "]" * 41 + "\n", "n.yaml")
    with pytest.raises(YamlError, match="more than 20000 nodes"):
        parse_yaml("a: [" + ", ".join(["1"] * 20001) + "]\n", "n.yaml")


# ------------------------------------------------------------------ positions


def _scalar(text: str) -> ScalarNode:
    root = parse_yaml(text, "s.yaml")
    assert isinstance(root, MapNode)
    node = root.items[0][1]
    assert isinstance(node, ScalarNode)
    return node


@pytest.mark.parametrize(("text", "word", "where"), [
    ("when: SF1 > foo\n", "foo", (1, 13)),
    ("when: 'SF1 >  foo'\n", "foo", (1, 15)),
    ('when: "SF1 > \\"x\\" + foo"\n', "foo", (1, 22)),
    ("when: 'it''s foo'\n", "foo", (1, 14)),
    ("when: SF1 > 3 and\n  foo > 1\n", "foo", (2, 3)),
    ("when: >-\n  SF1 > 3\n    and foo\n", "foo", (3, 9)),
    ("when: |  # a comment\n  SF1 > 3 and\n  foo\n", "foo", (3, 3)),
    ("when: 'SF1 > 3 and\n   foo'\n", "foo", (2, 4)),
    ("when: \"SF1 >\\t3 and foo\"\n", "foo", (1, 21)),  # the source has 2 chars for \\t
])
def test_loc_at_for_every_scalar_style(text: str, word: str, where: tuple[int, int]) -> None:
    node = _scalar(text)
    assert isinstance(node.raw, str)
    assert node.loc_at(node.raw.index(word)) == Loc("s.yaml", *where)


def test_expression_errors_point_into_multi_line_scalars() -> None:
    text = MINI.replace("    when: SF1 > d_min + W",
                        "    when: >-\n      SF1 > d_min\n      + Wdth")
    (err,) = errors_of(text)
    assert (err.loc, err.message) == (Loc("m.yaml", 20, 9), "unknown name 'Wdth'")
    text = MINI.replace("    when: SF1 > d_min + W", '    when: "SF1 >\n      d_mn + W"')
    (err,) = errors_of(text)
    assert err.loc == Loc("m.yaml", 19, 7)
    assert "did you mean 'd_min'" in err.message
    text = MINI.replace("speed: 100, steer: 0}", "speed: 100, steer: '  bad'}")
    (err,) = errors_of(text)
    assert err.loc == Loc("m.yaml", 12, 49)  # after the quote and the two blanks


def test_guard_loc_is_inside_the_quotes() -> None:
    t = load_text(MINI.replace("when: SF1 > d_min + W", "when: 'SF1 > d_min + W'"), "m.yaml")
    assert t.transitions[0].guard_loc == Loc("m.yaml", 18, 12)


# ------------------------------------------------------------------ names and scopes


def test_forward_reference_among_constants() -> None:
    err = one_error(MINI.replace("  d_min: 0.15 * W", "  d_min: 0.15 * W + margin\n  margin: 5"))
    assert err.loc == Loc("m.yaml", 4, 21)
    assert err.message.startswith("'margin' is defined later, at line 5;")
    err = one_error(MINI.replace("  d_min: 0.15 * W", "  d_min: 0.15 * W\nderived:\n  aa: bb\n"
                                                      "  bb: 2"))
    assert err.loc == Loc("m.yaml", 6, 7)
    assert "'bb' is defined later, at line 7" in err.message
    err = one_error(MINI.replace("theta_max: 30 deg}", "theta_max: 30 deg, v_max: d_min}"))
    assert "'d_min' is defined later, at line 4" in err.message


@pytest.mark.parametrize(("old", "new", "message"), [
    ("  d_min: 0.15 * W", "  d_min: SF1 / 2",
     "'SF1' is an input (line 6); constants, ranges and initial values cannot read inputs"),
    ("registers: {p: 0}", "registers: {p: 0, q: p}",
     "'p' is a register (line 7); constants, ranges and initial values cannot read registers"),
    ("    when: SF1 > d_min + W", "    when: steer > 0",
     "'steer' is an output; only invariants can read outputs"),
    ("    when: SF1 > d_min + W", "    when: gap_front > 0",
     "'gap_front' is a final-pose metric; only acceptance criteria can read it"),
    ("    set: {p: SF1}\n", "    set: {p: SF1}\nacceptance:\n  - {id: a, require: p > 0}\n",
     "'p' is a register (line 7); acceptance criteria cannot read registers"),
    ("  d_min: 0.15 * W", "  d_min: 0.15 * W\n  pi: 3",
     "'pi' is a reserved name"),
    ("  d_min: 0.15 * W", "  d_min: 0.15 * W\n  W: 3",
     "'W' is already defined as a constant at line 2"),
])
def test_names_read_where_they_cannot_be(old: str, new: str, message: str) -> None:
    err = one_error(MINI.replace(old, new))
    assert message in err.message


def test_invariants_may_read_outputs_and_registers() -> None:
    t = load_text(MINI + "invariants:\n  - {id: lim, always: abs(steer) <= theta_max and p >= 0}\n",
                  "m.yaml")
    assert t.invariants[0].expr.names() == {"steer", "theta_max", "p"}


# ------------------------------------------------------------------ schema messages


@pytest.mark.parametrize(("registers", "where", "message"), [
    ("{p: {init: 0, rnge: [0, 1]}}", (7, 26),
     "registers.p.rnge: unknown key 'rnge' (did you mean 'range'?); allowed: doc, init, range, "
     "unit"),
    ("{p: {range: [0, 1]}}", (7, 16), "registers.p: missing required key 'init'"),
    ("{p: {init: [0]}}", (7, 23),
     "registers.p.init: expected an expression (a number or a string such as 'W / 2'), got a list"),
    ("{p: [0, 1]}", (7, 16),
     "registers.p: expected an expression (a number or a string such as 'W / 2') or a mapping "
     "with init, doc, range, unit, got a list"),
    ("{p: }", (7, 15), "got nothing (null)"),
    ("{p: {init: 0, range: [0]}}", (7, 33), "a range is written [low, high]"),
])
def test_register_shorthand_vs_long_form_messages(
        registers: str, where: tuple[int, int], message: str) -> None:
    text = MINI.replace("registers: {p: 0}", f"registers: {registers}")
    err = one_error(text.replace("    set: {p: SF1}\n", ""))
    assert err.loc == Loc("m.yaml", *where)
    assert message in str(err)


def test_register_long_form_loads() -> None:
    t = load_text(MINI.replace("registers: {p: 0}",
                               "registers: {p: {init: 5, range: [0, 2 * W], unit: mm}}"), "m.yaml")
    r = t.register("p")
    assert (r.init, r.lo, r.hi, r.unit) == (5.0, 0.0, 520.0, "mm")
    err = one_error(MINI.replace("registers: {p: 0}", "registers: {p: {init: 9, range: [0, 1]}}"))
    assert "initial value 9 is outside the range [0, 1]" in err.message


def test_expression_fields_refuse_collections() -> None:
    err = one_error(MINI.replace("speed: 100, steer: 0}", "speed: {v: 1}, steer: 0}"))
    assert "states.SEARCH.speed: expected an expression" in str(err) and "got a mapping" in str(err)


# ------------------------------------------------------------------ did you mean


@pytest.mark.parametrize(("word", "candidates", "suggestion"), [
    ("SF4", ["SF1", "SR1", "heading"], "SF1"),
    ("parked", ["SEARCH", "PARKED"], "PARKED"),
    ("r_MIN", ["R_min", "p_min"], "R_min"),
    ("PARKD", ["PARKED", "SEARCH"], "PARKED"),
    ("intial", ["initial", "final"], "initial"),
    ("odometr", ["odometer", "heading"], "odometer"),
    ("zzz", ["SF1", "SR1"], None),
    ("SF1", ["SF1"], None),           # never the word itself
    ("x", [], None),
])
def test_did_you_mean(word: str, candidates: list[str], suggestion: str | None) -> None:
    got = did_you_mean(word, candidates)
    assert got == (f" (did you mean '{suggestion}'?)" if suggestion else "")


# ------------------------------------------------------------------ reading files


def test_read_source(tmp_path: Path) -> None:
    p = tmp_path / "bom.yaml"
    p.write_bytes(b"\xef\xbb\xbf" + MINI.encode())
    text, name = read_source(p)
    assert text == MINI and name == str(p)
    assert load(p).id == "mini"
    assert resolve_source("paper") == Path(rules.bundled_tables()["paper"])
    with pytest.raises(FileError, match=r"no such file or bundled table 'papr' \(did you mean "
                                        r"'paper'\?\)"):
        resolve_source("papr")


def test_multiple_documents_and_non_mapping() -> None:
    err = one_error(MINI + "---\ntable: x\n")
    assert err.loc == Loc("m.yaml", 20, 1) and "more than one YAML document" in err.message
    err = one_error("[1, 2]\n")
    assert err.message == "expected a mapping, got a list"


def test_seq_and_map_nodes_carry_positions() -> None:
    root = parse_yaml("a:\n  - x\n  - {b: 1}\n", "p.yaml")
    assert isinstance(root, MapNode)
    seq = root.get("a")
    assert isinstance(seq, SeqNode) and seq.loc == Loc("p.yaml", 2, 3)
    assert seq.items[1].loc == Loc("p.yaml", 3, 5)
