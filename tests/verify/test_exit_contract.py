"""The verdict word, the summary line and the exit code always agree."""

from __future__ import annotations

import pytest

from baliza.verify.report import to_json_data, to_text
from baliza.verify.report.text import summary_line
from baliza.verify.results import Location, Report, Result, Verdict

LOC = Location("t.yaml", 3, 5)


def _r(verdict: Verdict, severity: str, kind: str = "guard.gap", rid: str = "x") -> Result:
    return Result(f"{kind}.{rid}", kind, verdict, LOC, f"{verdict.value} {severity}",
                  severity=severity)


P, V, U = Verdict.PROVED, Verdict.VIOLATED, Verdict.UNKNOWN


@pytest.mark.parametrize(("results", "strict", "verdict", "code"), [
    ([_r(P, "error")], False, P, 0),
    ([_r(P, "error"), _r(V, "info")], False, P, 0),
    ([_r(V, "warning")], False, P, 0),
    ([_r(V, "warning")], True, V, 1),
    ([_r(U, "warning")], False, P, 0),
    ([_r(U, "warning")], True, U, 3),
    ([_r(U, "info")], True, P, 0),
    ([_r(U, "error"), _r(V, "warning")], False, U, 3),
    ([_r(U, "error"), _r(V, "error")], False, V, 1),
])
def test_verdict_and_exit_code(results: list[Result], strict: bool, verdict: Verdict,
                               code: int) -> None:
    report = Report("t", "t.yaml", results, strict=strict)
    assert report.verdict is verdict and report.exit_code == code
    line = summary_line(report)
    assert line.split("-- verdict: ")[1].startswith(f"{verdict.value.upper()} (exit {code})")
    data = to_json_data(report)
    assert data["verdict"] == verdict.value and data["exit_code"] == code


def test_summary_counts_every_severity() -> None:
    report = Report("t", "t.yaml", [_r(V, "error", rid="a"), _r(V, "warning", rid="b"),
                                    _r(V, "info", rid="c"), _r(U, "error", rid="d"),
                                    _r(U, "info", rid="e"), _r(P, "error", rid="f")])
    line = summary_line(report)
    assert line.startswith("6 results: 1 proved, 3 violated (1 errors, 1 warnings, 1 notes), "
                           "2 unknown (1 errors, 1 warnings or notes)")


def test_reported_but_not_failing_is_said() -> None:
    report = Report("t", "t.yaml", [_r(P, "error"), _r(V, "warning", rid="w")])
    assert "1 result is reported without failing the run (--strict makes warnings fail it)" \
        in summary_line(report)


def test_notes_have_their_own_mark_and_hidden_results_are_announced() -> None:
    results = [_r(V, "info", rid="stay"), _r(P, "info", kind="structure.unreachable", rid="A"),
               _r(P, "info", kind="structure.unreachable", rid="B")]
    text = to_text(Report("t", "t.yaml", results))
    line = next(ln for ln in text.splitlines() if "guard.gap.stay" in ln)
    assert line.split() == ["•", "note", "guard.gap.stay"]
    assert "(2 more proved, not shown; -v shows every result)" in text
    verbose = to_text(Report("t", "t.yaml", results), verbose=True)
    assert "not shown" not in verbose and "structure.unreachable.A" in verbose


def test_witness_values_keep_the_digits_a_guard_needs() -> None:
    from baliza.verify.report.text import trace_table

    rows = [{"step": 0, "state": "A", "inputs": {"SF1": 299.0000000001, "SR1": 150.5},
             "registers": {"p": 1.0 / 3.0}, "outputs": {}}]
    text = "\n".join(trace_table(rows))
    assert "SF1=299.0000000001" in text and "SR1=150.5" in text
    assert f"p={1.0 / 3.0!r}" in text
