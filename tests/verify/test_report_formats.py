"""Report formats: JSON against its schema, SARIF 2.1.0 keys, JUnit XML, text."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any
from xml.etree import ElementTree as ET

import jsonschema

from baliza.verify import report as rep
from baliza.verify.report import sarif
from baliza.verify.results import Report


def _schema() -> dict:
    return json.loads(resources.files("baliza.verify.report").joinpath("schema.json").read_text())


def test_json_validates(paper_report: Report) -> None:
    data = json.loads(rep.to_json(paper_report))
    jsonschema.validate(data, _schema())
    assert data["table"] == "paper" and data["verdict"] == "violated"
    ids = [r["id"] for r in data["results"]]
    assert len(ids) == len(set(ids))


def test_json_validates_for_a_defect(report_of: Any, report_of_text: Any) -> None:
    from pathlib import Path

    path = Path(__file__).parent.parent / "data" / "defects" / "div_zero.yaml"
    data = json.loads(rep.to_json(report_of(str(path))))
    jsonschema.validate(data, _schema())
    assert data["verdict"] == "violated"
    bad = [r for r in data["results"] if r["kind"] == "partial.division"
           and r["verdict"] == "violated"]
    assert bad and bad[0]["witness"]["trace"][-1]["error"]


def test_schema_rejects_wrong_verdict(paper_report: Report) -> None:
    data = json.loads(rep.to_json(paper_report))
    data["results"][0]["verdict"] = "maybe"
    try:
        jsonschema.validate(data, _schema())
    except jsonschema.ValidationError:
        return
    raise AssertionError("schema accepted an invalid verdict")


def test_sarif(paper_report: Report) -> None:
    data = json.loads(rep.to_sarif(paper_report))
    assert data["version"] == "2.1.0"
    run = data["runs"][0]
    assert run["tool"]["driver"]["name"] == "baliza"
    rules = {r["id"] for r in run["tool"]["driver"]["rules"]}
    for res in run["results"]:
        assert res["ruleId"] in rules
        assert res["level"] in ("none", "note", "warning", "error")
        assert res["message"]["text"]
        region = res["locations"][0]["physicalLocation"]["region"]
        assert region["startLine"] >= 1
    levels = {r["properties"]["id"]: r["level"] for r in run["results"]}
    assert levels["structure.unused.input.SF2"] == "warning"
    assert levels["invariant.steer-limit"] == "none"


def test_junit(paper_report: Report) -> None:
    root = ET.fromstring(rep.to_junit(paper_report).split("?>", 1)[1])
    suite = root.find("testsuite")
    assert suite is not None
    cases = suite.findall("testcase")
    assert len(cases) == len(paper_report.results)
    failed = [c.get("name") for c in cases if c.find("failure") is not None]
    assert suite.get("failures") == str(len(failed)) and failed == ["liveness.stuck.ARC1"]


def test_junit_failure_for_violated_error(report_of: Any, report_of_text: Any) -> None:
    from pathlib import Path

    path = Path(__file__).parent.parent / "data" / "defects" / "steer_beyond.yaml"
    root = ET.fromstring(rep.to_junit(report_of(str(path))).split("?>", 1)[1])
    failed = [c.get("name") for c in root.iter("testcase") if c.find("failure") is not None]
    assert "invariant.steer-limit" in failed


def test_text(paper_report: Report) -> None:
    text = rep.to_text(paper_report)
    assert "verdict: VIOLATED (exit 1)" in text.splitlines()[-1]
    assert "paper" in text and ":162:" in text or ":16" in text
    ascii_text = rep.to_text(paper_report, ascii_only=True, verbose=True)
    ascii_text.encode("ascii")
    assert "step  state" in ascii_text   # a witness table


def test_sarif_relative_uris_resolve_from_the_root(paper_report: Report) -> None:
    """Bundled tables are named by their relative path; SARIF gives a relative URI
    with ``uriBaseId`` and maps the base in ``originalUriBaseIds``."""
    from pathlib import Path
    from urllib.parse import unquote, urlparse

    data = json.loads(rep.to_sarif(paper_report))
    run = data["runs"][0]
    base = run["originalUriBaseIds"][sarif.SRCROOT]["uri"]
    assert base.startswith("file://") and base.endswith("/")
    root = Path(unquote(urlparse(base).path))
    for res in run["results"]:
        art = res["locations"][0]["physicalLocation"]["artifactLocation"]
        assert art["uri"] == "rules/tables/paper.yaml"
        assert art["uriBaseId"] == sarif.SRCROOT
        assert (root / art["uri"]).is_file()
    assert (Path.cwd() / "rules/tables/paper.yaml").samefile(root / "rules/tables/paper.yaml")
    assert sarif._artifact("/abs/dir/a b.yaml") == {"uri": "file:///abs/dir/a%20b.yaml"}
    assert sarif._artifact("<variant>")["uri"] == "%3Cvariant%3E"
