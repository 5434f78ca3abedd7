"""JUnit XML: one ``testcase`` per result; ``failure`` for a violated error, ``error``
for an unknown error, ``skipped`` for other unknowns."""

from __future__ import annotations

from xml.etree import ElementTree as ET

from baliza.verify.report.common import summary, where
from baliza.verify.report.text import trace_table
from baliza.verify.results import Report, Verdict


def to_junit(report: Report) -> str:
    """JUnit XML: a test case per result (see the module docstring)."""
    s = summary(report)
    failures = s["errors"]
    errors = s["inconclusive"]
    skipped = sum(r.verdict is Verdict.UNKNOWN and r.severity != "error" for r in report.results)
    suites = ET.Element("testsuites", name="baliza", tests=str(len(report.results)),
                        failures=str(failures), errors=str(errors),
                        time=f"{report.seconds:.3f}")
    suite = ET.SubElement(suites, "testsuite", name=f"baliza.{report.table}",
                          tests=str(len(report.results)), failures=str(failures),
                          errors=str(errors), skipped=str(skipped),
                          time=f"{report.seconds:.3f}")
    for r in report.results:
        case = ET.SubElement(suite, "testcase", classname=r.kind, name=r.id,
                             time=f"{r.seconds:.3f}")
        loc = where(r)
        text = f"{loc}: {r.message}" if loc else r.message
        if r.witness and r.witness.get("trace"):
            text += "\n" + "\n".join(trace_table(r.witness["trace"], ascii_only=True))
        if r.verdict is Verdict.VIOLATED and r.severity == "error":
            ET.SubElement(case, "failure", message=r.message, type=r.kind).text = text
        elif r.verdict is Verdict.UNKNOWN and r.severity == "error":
            ET.SubElement(case, "error", message=r.message, type="unknown").text = text
        elif r.verdict is Verdict.UNKNOWN:
            ET.SubElement(case, "skipped", message=r.message)
        elif r.verdict is Verdict.VIOLATED:
            ET.SubElement(case, "system-out").text = f"{r.severity}: {text}"
    return ET.tostring(suites, encoding="unicode", xml_declaration=True) + "\n"

