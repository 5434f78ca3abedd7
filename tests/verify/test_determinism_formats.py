"""Verdicts do not depend on the report format or on ``PYTHONHASHSEED``.

``baliza check FILE`` runs as a fresh process per report format (``json``,
``sarif``, ``text``) and hash seed (``PYTHONHASHSEED=0`` and ``12345``, which
change the iteration order of every set and dict of strings in the process); the
(result id, verdict) pairs read back from each format and the exit code must be
the same in every run. The tables: the two shipped ones and two single edits of
``paper`` (made here, by text replacement), whose verdicts differ from the
shipped table's.

Each check takes seconds, so each table gets four runs, not all six
format x seed combinations: ``json`` under both seeds (the hash seed alone
changes), ``sarif`` under one and ``text`` under the other (the format alone
changes, against the ``json`` run of the same seed). Every run is compared with
every other, so each format and each seed is covered; the format only picks the
renderer after :func:`baliza.verify.checks.run_checks` (``cli/commands/_judging.py``).
The runs of one table go concurrently.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
TABLES = ROOT / "rules" / "tables"

#: (format, PYTHONHASHSEED) of the runs of every table (see the module docstring)
RUNS: tuple[tuple[str, str], ...] = (("json", "0"), ("json", "12345"), ("sarif", "0"),
                                     ("text", "12345"))

#: single edits of paper.yaml: (old text, new text), each old text found exactly once
EDITS: dict[str, tuple[str, str]] = {
    "paper-arc1-steer": ("steer: -atan(l / R)", "steer: -atan(1.5 * l / R)"),
    "paper-refuse-le": ("when: R < R_min", "when: R <= R_min"),
}

#: a result line of the verbose ASCII text report: `` + proved   ID`` or
#: `` x violated ID [error]``; ``note`` is a violated result of severity info
_TEXT_RESULT = re.compile(r"^ ([+x?i]) (proved|violated|unknown|note) +(\S+)"
                          r"(?: \[(?:error|warning|info)\])?$")
_TEXT_SUMMARY = re.compile(r"^(\d+) results: (\d+) proved, (\d+) violated \(.*\), (\d+) unknown "
                           r"\(.*\) in [\d.]+ s -- verdict: ([A-Z]+) \(exit (\d+)\)")
_SARIF_VERDICT = {"pass": "proved", "fail": "violated", "open": "unknown"}


@dataclass(frozen=True)
class Outcome:
    """What one run says: (group, id, verdict) in the report's order, and the exit code."""

    results: tuple[tuple[str, str, str], ...]
    exit_code: int
    counts: tuple[int, int, int, int] | None = None  # text: results, proved, violated, unknown

    def pairs(self) -> list[tuple[str, str]]:
        """(id, verdict) in the text report's order: results grouped by the first
        word of their kind, groups in order of first appearance, report order within
        a group (the text format lists them so; JSON and SARIF in report order)."""
        groups: dict[str, list[tuple[str, str]]] = {}
        for g, rid, verdict in self.results:
            groups.setdefault(g, []).append((rid, verdict))
        return [p for ps in groups.values() for p in ps]


def _from_json(stdout: str) -> tuple[tuple[tuple[str, str, str], ...], int]:
    data = json.loads(stdout)
    return (tuple((r["kind"].split(".", 1)[0], r["id"], r["verdict"]) for r in data["results"]),
            data["exit_code"])


def _from_sarif(stdout: str) -> tuple[tuple[str, str, str], ...]:
    (run,) = json.loads(stdout)["runs"]
    out = []
    for r in run["results"]:
        props = r["properties"]
        assert r["partialFingerprints"]["balizaId"] == props["id"]
        assert _SARIF_VERDICT[r["kind"]] == props["verdict"], r
        out.append((r["ruleId"].split(".", 1)[0], props["id"], props["verdict"]))
    return tuple(out)


def _from_text(stdout: str, kinds: dict[str, str]) -> tuple[tuple[tuple[str, str, str], ...],
                                                           tuple[int, int, int, int], int]:
    """The verbose text report lists every result; the group of an id is taken from
    a JSON run (``kinds``: id -> group), where the text shows it as a heading."""
    results = []
    summary = None
    for line in stdout.splitlines():
        m = _TEXT_RESULT.match(line)
        if m:
            verdict = "violated" if m.group(2) == "note" else m.group(2)
            results.append((kinds.get(m.group(3), "?"), m.group(3), verdict))
        s = _TEXT_SUMMARY.match(line)
        if s:
            summary = s
    assert summary is not None, stdout[-2000:]
    counts = (int(summary.group(1)), int(summary.group(2)), int(summary.group(3)),
              int(summary.group(4)))
    return tuple(results), counts, int(summary.group(6))


def _run(path: Path, fmt: str, seed: str) -> subprocess.CompletedProcess[str]:
    extra = ["--verbose", "--ascii"] if fmt == "text" else []
    env = {**os.environ, "PYTHONHASHSEED": seed}
    return subprocess.run([sys.executable, "-m", "baliza", "check", str(path), "--format", fmt,
                           *extra], cwd=ROOT, env=env, capture_output=True, text=True,
                          check=False, timeout=300)


def _table(name: str, tmp_path: Path) -> Path:
    if name not in EDITS:
        return TABLES / f"{name}.yaml"
    old, new = EDITS[name]
    text = (TABLES / "paper.yaml").read_text(encoding="utf-8")
    assert text.count(old) == 1, old
    path = tmp_path / f"{name}.yaml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def _differences(a: list[tuple[str, str]], b: list[tuple[str, str]]) -> list[str]:
    da, db = dict(a), dict(b)
    out = [f"{i}: {da.get(i, '(absent)')} vs {db.get(i, '(absent)')}"
           for i in sorted(set(da) | set(db)) if da.get(i) != db.get(i)]
    if not out and a != b:
        out.append("same pairs in a different order")
    return out


@pytest.mark.parametrize("name", ["paper", "corrected", *EDITS])
def test_same_verdicts_in_every_format_and_hash_seed(name: str, tmp_path: Path) -> None:
    path = _table(name, tmp_path)
    with ThreadPoolExecutor(max_workers=max(2, min(len(RUNS), os.cpu_count() or 2))) as pool:
        procs = dict(zip(RUNS, pool.map(lambda r: _run(path, *r), RUNS), strict=True))
    for (fmt, seed), p in procs.items():
        assert p.returncode in (0, 1, 3), f"{fmt} PYTHONHASHSEED={seed}: exit " \
            f"{p.returncode}\n{p.stderr[-3000:]}"

    outcomes: dict[tuple[str, str], Outcome] = {}
    kinds: dict[str, str] = {}
    json_summaries: dict[str, Any] = {}
    for (fmt, seed), p in procs.items():
        if fmt == "json":
            results, code = _from_json(p.stdout)
            assert code == p.returncode
            outcomes[fmt, seed] = Outcome(results, p.returncode)
            kinds.update({rid: g for g, rid, _ in results})
            json_summaries[seed] = json.loads(p.stdout)["summary"]
        elif fmt == "sarif":
            outcomes[fmt, seed] = Outcome(_from_sarif(p.stdout), p.returncode)
    for (fmt, seed), p in procs.items():
        if fmt == "text":
            results, counts, code = _from_text(p.stdout, kinds)
            assert code == p.returncode
            outcomes[fmt, seed] = Outcome(results, p.returncode, counts)

    (first_run, first), *others = outcomes.items()
    problems = []
    for run, o in others:
        diff = _differences(first.pairs(), o.pairs())
        if o.exit_code != first.exit_code:
            diff.insert(0, f"exit {first.exit_code} vs {o.exit_code}")
        if diff:
            problems.append(f"{first_run} vs {run}: " + "; ".join(diff))
    assert not problems, f"{name}:\n" + "\n".join(problems)
    # the text report's own summary line agrees with the results it lists and with
    # the JSON summary (of every JSON run: they must agree with each other anyway)
    for o in outcomes.values():
        if o.counts is not None:
            verdicts = [v for _, _, v in o.results]
            assert o.counts == (len(verdicts), verdicts.count("proved"),
                                verdicts.count("violated"), verdicts.count("unknown"))
            for s in json_summaries.values():
                assert o.counts == (s["results"], s["proved"], s["violated"], s["unknown"])

    # JSON and SARIF list the results in the report's order: that order is the same too
    ordered = {run: o.results for run, o in outcomes.items() if run[0] != "text"}
    assert len(set(ordered.values())) == 1, f"{name}: the order of the results differs"
