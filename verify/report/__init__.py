"""Reports of a :class:`baliza.verify.results.Report`: text, JSON, SARIF 2.1.0, JUnit XML.

One module per format (:mod:`.text`, :mod:`.jsondoc`, :mod:`.sarif`, :mod:`.junit`),
what they share in :mod:`.common`, and :func:`render` to pick one by name. The JSON
document is described by the JSON Schema shipped beside them (``schema.json``).
May import ``baliza.rules`` and ``baliza.verify.results`` only.
"""

from __future__ import annotations

from typing import Any

from baliza.verify.report.jsondoc import to_json, to_json_data
from baliza.verify.report.junit import to_junit
from baliza.verify.report.sarif import to_sarif, to_sarif_data
from baliza.verify.report.text import to_text, trace_table
from baliza.verify.results import Report

__all__ = ["FORMATS", "render", "to_json", "to_json_data", "to_junit", "to_sarif",
           "to_sarif_data", "to_text", "trace_table"]

#: format name -> renderer (``text`` takes keyword options, see :func:`render`)
FORMATS = {"text": to_text, "json": to_json, "sarif": to_sarif, "junit": to_junit}


def render(report: Report, fmt: str, **kw: Any) -> str:
    """The report in format ``fmt`` (a key of :data:`FORMATS`); ``kw`` go to :func:`to_text`."""
    if fmt == "text":
        return to_text(report, **kw)
    return str(FORMATS[fmt](report))
