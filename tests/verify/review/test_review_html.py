"""The HTML review report: verdict as ``verify``, self-contained, traceable, escaped."""

from __future__ import annotations

import hashlib
import json
import platform
import re
from collections.abc import Callable
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from baliza.main import main
from baliza.rules import load
from baliza.verify.certify.cells import CertifyResult, CertifySpec
from baliza.verify.results import Verdict
from baliza.verify.review import build_review, to_html
from baliza.verify.review.html import slug
from baliza.verify.review.trace import category
from baliza.verify.solver.options import Options

Built = tuple[Any, Path]
#: as tests/verify/review/conftest.py (= tests/verify/conftest.TEST_RLIMIT)
RLIMIT = 3_000_000
SEARCH_BUDGET = 4
CERTIFY_CELLS = 1

PAPER_YAML = Path(load("paper").file)


class _Tags(HTMLParser):
    """Every start tag with its attributes, and the ids."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def _parse(text: str) -> _Tags:
    p = _Tags()
    p.feed(text)
    p.close()
    return p


@pytest.fixture(scope="module")
def paper_built(built: Callable[[str], Built]) -> Built:
    return built("paper")


@pytest.fixture(scope="module")
def paper_html(paper_built: Built) -> str:
    return paper_built[1].read_text(encoding="utf-8")


def test_verdict_and_exit_code_are_those_of_verify(paper_built: Built, tmp_path: Path,
                                                   shared_checks: None) -> None:
    review, _ = paper_built
    out = tmp_path / "verify.json"
    rc = main(["verify", "paper", "--rlimit", str(RLIMIT), "--search-budget",
               str(SEARCH_BUDGET), "--certify-cells", str(CERTIFY_CELLS), "--format", "json",
               "-o", str(out)])
    data = json.loads(out.read_text(encoding="utf-8"))
    assert rc == review.exit_code == data["exit_code"] == 1
    assert data["verdict"] == review.report.verdict.value == "violated"
    assert [r["id"] for r in data["results"]] == [r.id for r in review.report.results]
    text = to_html(review)
    assert "verdict: VIOLATED (exit 1)" in text  # the words of verify's summary line


def test_header_names_the_table_versions_and_machine(paper_html: str) -> None:
    import numpy
    import shapely
    import z3

    assert hashlib.sha256(PAPER_YAML.read_bytes()).hexdigest() in paper_html
    for v in (z3.get_version_string(), numpy.__version__, shapely.__version__,
              platform.python_version(), "baliza 0.1.0"):
        assert v in paper_html
    assert re.search(r"\d+ cores", paper_html)
    assert "baliza report paper -o paper.html" in paper_html
    assert "seed 0" in paper_html and f"budget {SEARCH_BUDGET} simulations" in paper_html


def test_self_contained(paper_html: str) -> None:
    tags = _parse(paper_html).tags
    scripts = [a for t, a in tags if t == "script"]
    assert len(scripts) == 1 and "src" not in scripts[0]
    imgs = [a for t, a in tags if t == "img"]
    assert imgs and all((a.get("src") or "").startswith("data:image/png;base64,") for a in imgs)
    for t, a in tags:
        for key in ("src", "href", "action", "data"):
            val = a.get(key) or ""
            assert not re.match(r"^\s*(https?:|//|ftp:|ws)", val), (t, key, val)
        assert not (t == "link" and a.get("rel") == "stylesheet")
    csp = [a for t, a in tags if t == "meta" and a.get("http-equiv") ==
           "Content-Security-Policy"]
    assert csp and "default-src 'none'" in (csp[0].get("content") or "")
    assert len(paper_html.encode()) < 3_000_000


def test_every_paper_step_is_traced_to_rules_and_verdicts(paper_built: Built) -> None:
    review, _ = paper_built
    table = review.table
    rows = {row.label: row for row in review.steps}
    assert [f"step {n}" for n in range(1, 6)] == [k for k in rows if k.startswith("step")]
    for n in range(1, 6):
        row = rows[f"step {n}"]
        assert row.elements and row.results
    cited = {e.name for row in review.steps for e in row.elements}
    assert cited == {s.name for s in table.states} | {t.id for t in table.transitions}
    html = to_html(review)
    for n in range(1, 6):
        m = re.search(rf'<tr id="step-{n}">(.*?)</tr>', html, re.S)
        assert m, n
        row_html = m.group(1)
        for el in rows[f"step {n}"].elements:
            assert f'href="#L{el.line}"' in row_html
        for k in rows[f"step {n}"].results:
            assert f'href="#{slug(k, review.report.results[k].id)}"' in row_html
    # every result is reachable from the matrix
    assert {k for row in review.steps for k in row.results} == set(range(len(
        review.report.results)))


def test_listing_badges_and_anchors(paper_built: Built, paper_html: str) -> None:
    review, _ = paper_built
    ids = {a.get("id") for _, a in _parse(paper_html).tags}
    n_lines = len(PAPER_YAML.read_text(encoding="utf-8").splitlines())
    assert {f"L{n}" for n in range(1, n_lines + 1)} <= ids
    for k, r in enumerate(review.report.results):
        assert slug(k, r.id) in ids
        assert r.location is not None
        line = re.search(rf'<div class="ln" id="L{r.location.line}">(.*?)</div>', paper_html,
                         re.S)
        assert line and f'href="#{slug(k, r.id)}"' in line.group(1), r.id
    hrefs = {(a.get("href") or "")[1:] for t, a in _parse(paper_html).tags
             if t == "a" and (a.get("href") or "").startswith("#")}
    assert hrefs <= ids, hrefs - ids


def test_findings_first_proofs_folded(paper_built: Built, paper_html: str) -> None:
    review, _ = paper_built
    results = review.report.results
    order = re.findall(r'<article class="result c-(\w+)" id="r(\d+)-', paper_html)
    cats = [c for c, _ in order]
    assert cats[0] == "violated" and results[int(order[0][1])].severity == "error"
    assert cats.index("proved") > max(i for i, c in enumerate(cats) if c != "proved")
    assert len(order) == len(results)
    proofs = paper_html[paper_html.index('<h3 id="proofs">'):]
    assert proofs.count('<details class="group"') >= 5
    assert all(category(r) != "proved" or r.verdict is Verdict.PROVED for r in results)


def test_closed_loop_finding_has_figures_and_replay(paper_built: Built,
                                                    paper_html: str) -> None:
    review, _ = paper_built
    cl = [r for r in review.report.results if r.id == "closed-loop.acceptance"]
    assert cl, [r.id for r in review.report.results]
    figs = review.figures[cl[0].id]
    assert [f.title for f in figs] == ["trajectory", "sensors"]
    assert all(f.data.startswith(b"\x89PNG") for f in figs)
    replay = review.replays[cl[0].id]
    assert replay.startswith("baliza sim paper --d ") and replay == cl[0].witness["replay"]
    assert f'data-cmd="{replay}"' in paper_html
    assert "<table class=\"steps\">" in paper_html  # witness traces as step tables


def test_coverage_of_paper(paper_built: Built) -> None:
    review, _ = paper_built
    cov = {t.id: t for t in review.coverage.transitions}
    assert cov["S1.gap-start"].fired["search"] > 0 and cov["S1.gap-start"].fired["sweep"] > 0
    assert review.coverage.runs["sweep"] == 15
    assert review.coverage.runs["search"] >= SEARCH_BUDGET
    html = to_html(review)
    assert "S1.gap-short" in html[html.index('id="coverage"'):]


def test_untrusted_table_text_is_escaped(tmp_path: Path, shared_checks: None) -> None:
    evil = "<script>window.pwned = 1</script>"
    text = PAPER_YAML.read_text(encoding="utf-8")
    text = text.replace("# mm, s, rad inside;", f"# {evil} mm, s, rad inside;", 1)
    text = re.sub(r"^source: >-", f"source: '\"><img src=x onerror=alert(1)> {evil}'\n"
                  "_old_source: >-", text, count=1, flags=re.M)
    text = text.replace("_old_source: >-", "doc2: >-", 1)
    text = re.sub(r"^doc2: >-\n(  .*\n)+", "", text, count=1, flags=re.M)
    text = text.replace('step: "step 1: forward controlled speed, watch SF1"',
                        f'step: "step 1: {evil} & <b>bold</b>"', 1)
    path = tmp_path / "evil.yaml"
    path.write_text(text, encoding="utf-8")
    table = load(str(path))
    assert evil in table.source
    review = build_review(table, str(path), Options(rlimit=RLIMIT), search_budget=0,
                          certify_cells=0,
                          sweep_cells=None, argv=["baliza", "report", str(path), "-o", evil])
    out = to_html(review)
    tags = _parse(out).tags
    assert sum(t == "script" for t, _ in tags) == 1
    assert not [a for t, a in tags if t == "img" and not (a.get("src") or "").startswith(
        "data:")]
    assert not any("onerror" in a for _, a in tags)
    assert not any(t == "b" for t, _ in tags)
    assert "&lt;script&gt;window.pwned = 1&lt;/script&gt;" in out
    assert "&lt;b&gt;bold&lt;/b&gt;" in out


def test_ids_with_markup_never_reach_the_report(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """Ids and state names are refused by the loader (exit 2) before anything is run;
    the free texts that may hold markup are escaped (the test above)."""
    text = PAPER_YAML.read_text(encoding="utf-8")
    for old, new in (("- id: S1.gap-start", "- id: '<script>x</script>'"),
                     ("  ARC1:\n", "  '<b>ARC1</b>':\n")):
        path = tmp_path / "evil-id.yaml"
        path.write_text(text.replace(old, new, 1), encoding="utf-8")
        assert main(["report", str(path), "-o", str(tmp_path / "r.html")]) == 2
        assert "error" in capsys.readouterr().err
    assert not (tmp_path / "r.html").exists()


def test_report_command_exit_codes(tmp_path: Path, shared_checks: None,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.html"
    assert main(["report", "paper", "-o", str(out), "--certify", str(tmp_path / "no.json")]) == 2
    assert "cannot read" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"table": "paper"}', encoding="utf-8")
    assert main(["report", "paper", "-o", str(out), "--certify", str(bad)]) == 2
    assert "not the JSON of 'baliza certify" in capsys.readouterr().err
    other = tmp_path / "other.json"
    other.write_text(json.dumps(CertifyResult(CertifySpec("x", (1.0, 2.0), (3.0, 4.0)), "corrected",
                                              [], 0.0, 0).to_json()), encoding="utf-8")
    assert main(["report", "paper", "-o", str(out), "--certify", str(other)]) == 2
    assert "certifies table 'corrected'" in capsys.readouterr().err
    assert main(["report", "paper", "-o", str(out), "--certify-cells", "-1"]) == 2
    assert main(["report", "paper", "-o", str(tmp_path / "r.txt")]) == 2
    assert main(["report", "paper", "-o", str(out), "--sweep-cells", "x"]) == 2
    assert main(["report", "paper", "-o", str(out), "--seed", "-1"]) == 2
    assert "--seed" in capsys.readouterr().err
    assert main(["report", "paper"]) == 2  # -o is required
    assert main(["report", str(tmp_path / "missing.yaml"), "-o", str(out)]) == 2
    assert not out.exists()


def test_report_command_writes_the_file(tmp_path: Path, shared_checks: None,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.html"
    rc = main(["report", "paper", "-o", str(out), "--rlimit", str(RLIMIT),
               "--search-budget", "0", "--sweep-cells", "0", "--certify-cells", "0"])
    # paper without the search: one error, liveness.stuck.ARC1, as for verify
    assert rc == 1
    html_text = out.read_text(encoding="utf-8")
    assert html_text.startswith("<!DOCTYPE html>")
    assert "liveness.stuck.ARC1" in html_text
    assert "verdict: VIOLATED (exit 1)" in capsys.readouterr().out


def test_certificate_section(paper_built: Built) -> None:
    """The certificate given with --certify is drawn as a map with its counts; the
    coarse certificate of verify is one result."""
    review, path = paper_built
    text = path.read_text(encoding="utf-8")
    section = text[text.index('id="certificate"'):]
    assert "What <code>baliza certify</code> proved for every run of each cell" in section
    assert "100.00 % of the area decided" in section
    assert "<td>parks-short</td><td>1</td>" in section
    assert section.index("<img") < section.index("</section>")
    assert [r.id for r in review.report.results if r.id == "closed-loop.certify"]
