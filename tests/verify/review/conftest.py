"""Reviews of the bundled tables, built once per session with small budgets.

The z3 analyses are shared with the other verification tests (the memoised
``check_results`` of ``tests/verify/conftest.py``, at ``TEST_RLIMIT``); the
closed-loop search gets 4 simulations, the sweep 3 x 5 cells and the coarse
certificate 1 cell, so a review costs a few seconds beyond the analysis. The review
of ``paper`` includes a one-cell certificate of ``baliza certify`` (``--certify``),
read back from its JSON.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from baliza.rules import load
from baliza.verify import checks
from baliza.verify.certify.cells import CertifyResult, CertifySpec, certify
from baliza.verify.review import Review, build_review, write_html
from baliza.verify.solver.options import Options

#: = tests/verify/conftest.TEST_RLIMIT (so that the analyses are shared)
RLIMIT = 3_000_000
SEARCH_BUDGET = 4
SWEEP = (3, 5)
CERTIFY_CELLS = 1

Built = tuple[Review, Path]


@pytest.fixture(scope="session")
def built(tmp_path_factory: pytest.TempPathFactory,
          memo_checks: Callable[..., object]) -> Callable[[str], Built]:
    """``built(rules)``: the review of ``rules`` and its HTML file (cached)."""
    cache: dict[str, Built] = {}

    def make(rules: str) -> Built:
        if rules not in cache:
            out = tmp_path_factory.mktemp("review") / f"{Path(rules).stem}.html"
            argv = ["baliza", "report", rules, "-o", out.name, "--rlimit", str(RLIMIT),
                    "--search-budget", str(SEARCH_BUDGET),
                    "--sweep-cells", f"{SWEEP[0]}:{SWEEP[1]}", "--certify-cells",
                    str(CERTIFY_CELLS)]
            cert = None
            if rules == "paper":
                cert = CertifyResult.from_json(certify(
                    CertifySpec("paper", (60.0, 62.5), (900.0, 902.5), cell=2.5,
                                min_cell=2.5), load(rules)).to_json())
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(checks, "check_results", memo_checks)
                review = build_review(load(rules), rules, Options(rlimit=RLIMIT),
                                      search_budget=SEARCH_BUDGET, sweep_cells=SWEEP,
                                      argv=argv, output=out.name,
                                      certify_cells=CERTIFY_CELLS, certificate=cert)
            cache[rules] = (review, write_html(review, out))
        return cache[rules]

    return make
