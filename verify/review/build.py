"""Build a review: run what ``baliza verify`` runs and gather the evidence around it.

:func:`build_review` returns a :class:`Review`, plain data that
:func:`baliza.verify.review.html.to_html` turns into one HTML document. It runs

1. :func:`verify.checks.run_checks` exactly as ``baliza verify`` does (the same
   options, the same verdict and exit code), its closed-loop search run by a
   reference engine that records its ticks, which :mod:`.coverage` counts, and
   the scenario of every simulation kept;
2. every closed-loop counterexample once more with the simulator's trace, for
   its trajectory and sensor figures (:mod:`baliza.sim.plot`);
3. a coarse (d, p) sweep by the batch kernel, observed for the coverage, drawn
   as the map of :func:`verify.sweep.plot.plot_map` with the verifier's boundary;
4. the state diagram (:func:`fsm.diagram_svg.to_svg`) and the traceability
   matrix (:mod:`.trace`).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from baliza.fsm.engine import TableController
from baliza.rules.model import Table
from baliza.verify.budget import CERTIFY_CELLS, SEARCH_BUDGET
from baliza.verify.results import Report, Verdict
from baliza.verify.review.coverage import Coverage, GuardProbe
from baliza.verify.review.trace import StepRow, matrix
from baliza.verify.solver.options import Options

#: cells of the default coarse sweep along d and along p
SWEEP_CELLS = (8, 16)


@dataclass(frozen=True)
class Figure:
    """An image embedded in the report.

    Attributes
    ----------
    title : str
    alt : str
        Text alternative (what the figure shows).
    mime : str
        ``image/png`` or ``image/svg+xml``.
    data : bytes
    command : str
        The command that draws the same figure.
    """

    title: str
    alt: str
    mime: str
    data: bytes
    command: str = ""


@dataclass(frozen=True)
class SweepSummary:
    """The coarse sweep of the review.

    Attributes
    ----------
    d, p : tuple of (float, float, int)
        Ranges ``(lo, hi, n)`` [mm].
    counts : dict of str to int
        Cells per outcome class.
    seconds : float
    note : str
        Why something is missing (the verifier's boundary), or empty.
    """

    d: tuple[float, float, int]
    p: tuple[float, float, int]
    counts: dict[str, int]
    seconds: float
    note: str = ""


@dataclass
class Review:
    """Everything the HTML report shows (see the module docstring).

    Attributes
    ----------
    table : Table
    rules : str
        How the user named the table (path or bundled name).
    source : str
        The rule file's text.
    sha256 : str
        Of the rule file's bytes.
    report : Report
        What ``baliza verify`` would report; its verdict and exit code are the run's.
    settings : dict
        Options, budgets and seeds of the run.
    argv : list of str
        The command line (``baliza report ...``).
    environment : dict of str to str
        Versions, date, machine.
    figures : dict of str to list of Figure
        Figures per result id.
    sweep_map : Figure or None
    sweep : SweepSummary or None
    coverage : Coverage
    steps : list of StepRow
    diagram : str
        The state diagram (SVG text).
    commands : dict of str to str
        What regenerates the report and each piece of evidence.
    replays : dict of str to str
        Per result id, the command that reproduces it.
    seconds : float
    certificate : CertifyResult or None
        The certificate of ``baliza certify`` the report includes (``--certify``).
    certificate_map : Figure or None
        Its map.
    """

    table: Table
    rules: str
    source: str
    sha256: str
    report: Report
    settings: dict[str, Any]
    argv: list[str]
    environment: dict[str, str]
    figures: dict[str, list[Figure]]
    sweep_map: Figure | None
    sweep: SweepSummary | None
    coverage: Coverage
    steps: list[StepRow]
    diagram: str
    commands: dict[str, str] = field(default_factory=dict)
    replays: dict[str, str] = field(default_factory=dict)
    seconds: float = 0.0
    certificate: Any = None
    certificate_map: Figure | None = None

    @property
    def exit_code(self) -> int:
        """The exit code of ``baliza verify`` on the same table and options."""
        return self.report.exit_code


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def environment() -> dict[str, str]:
    """Versions of baliza and of the libraries that decide verdicts, date and machine."""
    from importlib import metadata

    import numpy
    import shapely
    import z3

    try:
        baliza_version = metadata.version("baliza")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        baliza_version = "unknown"
    return {
        "baliza": baliza_version,
        "Python": platform.python_version(),
        "z3": z3.get_version_string(),
        "numpy": numpy.__version__,
        "shapely": shapely.__version__,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "machine": f"{platform.system()} {platform.machine()}, {_cpu()}, "
                   f"{os.cpu_count() or '?'} cores",
    }


def _png(path: Path) -> bytes:
    return path.read_bytes()


def _verify_command(rules: str, settings: dict[str, Any]) -> list[str]:
    """``baliza verify ...`` with the options of this run that differ from the defaults."""
    parts = ["baliza", "verify", rules]
    defaults = Options()
    if settings["depth"] != defaults.depth:
        parts += ["--depth", str(settings["depth"])]
    if settings["induction"] != defaults.induction:
        parts += ["--induction", str(settings["induction"])]
    if settings["rlimit"] != defaults.rlimit:
        parts += ["--rlimit", str(settings["rlimit"])]
    if settings["timeout"] != defaults.timeout:
        parts += ["--timeout", repr(settings["timeout"])]
    if settings["search_budget"] != SEARCH_BUDGET:
        parts += ["--search-budget", str(settings["search_budget"])]
    if settings["search_seed"]:
        parts += ["--search-seed", str(settings["search_seed"])]
    if settings.get("certify_cells", CERTIFY_CELLS) != CERTIFY_CELLS:
        parts += ["--certify-cells", str(settings["certify_cells"])]
    for flag in ("max_step", "no_missing", "strict"):
        if settings.get(flag):
            parts.append("--" + flag.replace("_", "-"))
    if settings.get("odometer"):
        parts += ["--odometer", settings["odometer"]]
    return parts


def _range(r: tuple[float, float, int]) -> str:
    return f"{r[0]!r}:{r[1]!r}:{r[2]}"


def build_review(table: Table, rules: str, options: Options, *,
                 search_budget: int = SEARCH_BUDGET, search_seed: int = 0,
                 strict: bool = False, sweep_cells: tuple[int, int] | None = SWEEP_CELLS,
                 argv: Sequence[str] = (), output: str = "review.html",
                 certify_cells: int = CERTIFY_CELLS, certificate: Any = None) -> Review:
    """Run the checks of ``baliza verify`` on ``table`` and gather the evidence.

    Parameters
    ----------
    table : Table
        The loaded table.
    rules : str
        How the user named it (replay commands use it).
    options : Options
        Solver options, as ``baliza verify`` builds them.
    search_budget, search_seed : int
        The closed-loop search of ``baliza verify`` (0: none).
    strict : bool
        Warnings decide the verdict too (``--strict``).
    sweep_cells : (int, int) or None
        Cells of the coarse sweep along d and p (``None``: no sweep).
    certify_cells : int
        Cells of ``baliza verify``'s coarse certificate (0: none).
    certificate : CertifyResult or None
        A certificate of ``baliza certify`` (read from its ``--json``) to show as a map.
    argv : sequence of str
        The command line, for the header and the reproduction section.
    output : str
        The report's file name (for the reproduction commands).

    Returns
    -------
    Review
    """
    from baliza.verify.checks import SEARCH_SPACE, run_checks

    t0 = time.perf_counter()
    raw = Path(table.file).read_bytes()
    source = raw.decode("utf-8", errors="replace")
    probe = GuardProbe(table)
    evaluations: list[Any] = []
    engines: list[TableController] = []

    def engine(t: Table) -> TableController:
        engines.append(TableController(t, record=True))
        return engines[-1]

    def seen(ev: Any) -> None:  # the last engine built ran this simulation
        evaluations.append(ev)
        probe.observe_steps("search", engines[-1].trace)
        engines.clear()

    report = run_checks(table, options, geometry=True, closed_loop=search_budget > 0,
                        rules=rules, search_budget=search_budget, search_seed=search_seed,
                        strict=strict, on_eval=seen, controller=engine,
                        certify_cells=certify_cells)
    settings: dict[str, Any] = {
        "depth": options.depth, "induction": options.induction, "rlimit": options.rlimit,
        "timeout": options.timeout, "search_budget": search_budget,
        "search_seed": search_seed, "search_method": "hypothesis", "search_space": SEARCH_SPACE,
        "max_step": options.max_step, "no_missing": not options.missing,
        "odometer": options.odometer, "strict": strict, "certify_cells": certify_cells,
    }
    commands: dict[str, str] = {}
    replays: dict[str, str] = {}
    verify_cmd = _verify_command(rules, settings)
    with tempfile.TemporaryDirectory(prefix="baliza-report-") as tmp:
        figures = _closed_loop_figures(table, rules, report, evaluations, Path(tmp), replays)
        sweep_map, sweep = None, None
        if sweep_cells is not None and min(sweep_cells) > 0:
            sweep_map, sweep, cmd = _sweep(table, rules, probe, sweep_cells, Path(tmp))
            commands["the (d, p) map"] = cmd
            settings["sweep"] = {"d": sweep.d, "p": sweep.p, "noise": False, "seeds": 1}
        cert_map = None
        if certificate is not None:
            from baliza.verify.certify.plot import plot_certificate

            plot_certificate(certificate, Path(tmp) / "certificate.png", table)
            cert_cmd = ["baliza", "certify", rules, "--json"]
            cert_map = Figure("the certified (d, p) map",
                              "cells of (d, p) coloured by the verdict proved for every run "
                              "in them, with the verifier's p*(d)", "image/png",
                              (Path(tmp) / "certificate.png").read_bytes(), shlex.join(cert_cmd))
            commands["the certificate"] = shlex.join(cert_cmd)
    from baliza.fsm.diagram_svg import to_svg

    report_cmd = list(argv) if argv else ["baliza", "report", rules, "-o", output]
    commands = {
        "this report": shlex.join(report_cmd),
        "every verdict (text; add --format json for the data)": shlex.join(verify_cmd + ["-v"]),
        **commands,
        "the state diagram (Graphviz DOT)": shlex.join(["baliza", "diagram", rules, "--format",
                                                        "dot"]),
    }
    for r in report.results:
        w = r.witness or {}
        if isinstance(w.get("replay"), str) and r.kind.startswith("closed-loop"):
            replays.setdefault(r.id, w["replay"])
        else:
            replays.setdefault(r.id, shlex.join(verify_cmd + ["-v"]))
    lines = source.splitlines()
    return Review(
        table=table, rules=rules, source=source, sha256=hashlib.sha256(raw).hexdigest(),
        report=report, settings=settings, argv=report_cmd, environment=environment(),
        figures=figures, sweep_map=sweep_map, sweep=sweep, coverage=probe.coverage,
        certificate=certificate, certificate_map=cert_map,
        steps=matrix(table, lines, report.results), diagram=to_svg(table),
        commands=commands, replays=replays, seconds=time.perf_counter() - t0)


def _closed_loop_figures(table: Table, rules: str, report: Report,
                         evaluations: Sequence[Any], tmp: Path,
                         replays: dict[str, str]) -> dict[str, list[Figure]]:
    """Trajectory and sensor figures of every closed-loop counterexample: its scenario
    is the simulation of the search whose replay command the result carries."""
    from baliza.sim import plot
    from baliza.verify.closedloop.world import build_world, simulate

    out: dict[str, list[Figure]] = {}
    for k, r in enumerate(report.results):
        if not (r.kind.startswith("closed-loop") and r.verdict is Verdict.VIOLATED):
            continue
        rep = (r.witness or {}).get("replay")
        if not isinstance(rep, str):
            continue
        sc = next((ev.scenario for ev in evaluations
                   if ev.scenario.replay_command(rules) == rep), None)
        if sc is None:
            continue
        outcome = simulate(table, sc, record=True)
        world = build_world(table, sc)
        traj = plot.plot_trajectory(outcome, world, tmp / f"traj-{k}.png",
                                    title=f"{table.id}: {r.id}")
        sens = plot.plot_sensors(outcome, tmp / f"sensors-{k}.png",
                                 title=f"{table.id}: sensors of {r.id}")
        stem = rep.split(" ", 2)[2] if rep.count(" ") >= 2 else rep
        out[r.id] = [
            Figure("trajectory", f"trajectory of the counterexample of {r.id}: the car's path "
                   f"and footprints among the parked cars and the kerb, outcome "
                   f"{outcome.kind}", "image/png", _png(traj),
                   f"baliza sim {stem} --plot traj.png"),
            Figure("sensors", f"sensor readings, heading, odometer and commands over time for "
                   f"the counterexample of {r.id}, with the controller states", "image/png",
                   _png(sens), f"baliza sim {stem} --sensors-plot sensors.png"),
        ]
        replays[r.id] = rep
    return out


def _sweep(table: Table, rules: str, probe: GuardProbe, cells: tuple[int, int],
           tmp: Path) -> tuple[Figure, SweepSummary, str]:
    """The coarse (d, p) sweep by the batch kernel, observed by ``probe``, and its map."""
    from baliza.verify.closedloop.world import Scenario
    from baliza.verify.sweep.batch import simulate_batch
    from baliza.verify.sweep.grid import SweepResult, SweepSpec, default_ranges, linspace
    from baliza.verify.sweep.plot import plot_map

    t0 = time.perf_counter()
    (d_lo, d_hi, _), (p_lo, p_hi, _) = default_ranges(table)
    d_r = (float(d_lo), float(d_hi), int(cells[0]))
    p_r = (float(p_lo), float(p_hi), int(cells[1]))
    spec = SweepSpec(rules, linspace(*d_r), linspace(*p_r))
    grid = spec.cells()
    run = simulate_batch(table, [Scenario(d, p) for d, p in grid],
                         controller=probe.kernel_controller("sweep"))
    rows = [{"d": repr(float(d)), "p": repr(float(p)), "outcome": run.outcome_class(i)}
            for i, (d, p) in enumerate(grid)]
    res = SweepResult(spec, rows, len(rows), time.perf_counter() - t0)
    path = tmp / "map.png"
    drawn = plot_map(res, path, table)
    cmd = shlex.join(["baliza", "sweep", rules, "--d", _range(d_r), "--p", _range(p_r),
                      "--plot", "map.png"])
    counts = res.counts()
    summary = SweepSummary(d_r, p_r, {k: v for k, v in counts.items() if v},
                           time.perf_counter() - t0, str(drawn.get("note", "")))
    alt = (f"outcome map over lateral distance d and gap length p for table {table.id}: "
           + ", ".join(f"{v} cells {k}" for k, v in summary.counts.items())
           + "; the black line is the verifier's boundary p*(d)")
    return Figure("(d, p) map", alt, "image/png", _png(path), cmd), summary, cmd


__all__ = ["SWEEP_CELLS", "Figure", "Review", "SweepSummary", "build_review", "environment"]
