"""The review report of ``baliza report``: one self-contained HTML document.

:func:`build_review` (:mod:`.build`) runs what ``baliza verify`` runs and gathers
the evidence around it into a :class:`Review` (plain data); :func:`to_html`
(:mod:`.html`) writes it as HTML with everything inline (CSS, images as data
URIs, a few lines of script), no network access. :mod:`.trace` is the
traceability matrix (paper step -> states and transitions -> results),
:mod:`.coverage` the transition and comparison coverage of the simulations.
May import every part of ``baliza.verify`` (it runs them all), ``baliza.fsm``,
``baliza.sim`` and ``baliza.rules``.
"""

from __future__ import annotations

from baliza.verify.review.build import Figure, Review, SweepSummary, build_review
from baliza.verify.review.html import to_html, write_html

__all__ = ["Figure", "Review", "SweepSummary", "build_review", "to_html", "write_html"]
