"""What ``baliza sim``, ``manual`` and ``drive`` share: the world options, the run, the report."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

EXIT_OK, EXIT_INVALID = 0, 2


def add_world_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--d", type=float, default=None, help="lateral distance to the parked row [mm]")
    p.add_argument("--p", type=float, default=None, help="gap length between parked cars [mm]")
    p.add_argument("--scenario", metavar="FILE", help="scenario file instead of the paper layout")
    p.add_argument("--noise", action="store_true", help="sensor noise on (default off)")
    p.add_argument("--seed", type=int, default=0, help="seed of all randomness (default 0)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a sensor fault, e.g. 'SF1:dropout@2-3.5' (repeatable; the "
                   "fault specs are below; a scenario file's faults are added)")
    p.add_argument("--world", action="append", default=[], metavar="KEY=VALUE",
                   help="paper-layout option: kerb_gap, start_offset, rear_misalign=DY,DPHI, "
                   "front_misalign=DY,DPHI, start_lateral [mm], start_heading [rad]")
    p.add_argument("--scan-phase", type=float, default=0.0, metavar="S",
                   help="time of the first laser scan [s], in [0, 0.1): the scans' timing "
                   "against the steps")
    p.add_argument("--dt", type=float, default=0.02, help="simulator step [s]")
    p.add_argument("--t-max", type=float, default=120.0, help="time limit [s]")
    p.add_argument("--plot", metavar="FILE", help="trajectory figure (.png or .svg)")
    p.add_argument("--sensors-plot", metavar="FILE", help="sensor time-series figure")


def wrapped(text: str) -> str:
    """``text`` as a paragraph of 79 columns (descriptions of raw-formatted help)."""
    import textwrap

    return textwrap.fill(text, 79, break_on_hyphens=False)


def fault_epilog() -> str:
    """The fault vocabulary, for the ``--help`` of the closed-loop commands."""
    from baliza.sim.faults import describe_faults

    return describe_faults()


def check_numbers(args: argparse.Namespace) -> None:
    """Every option of a closed-loop run, before the run (see ``_options``)."""
    from baliza.commands import _options as opt
    from baliza.main import UsageError

    opt.time_step(args.dt, args.t_max)
    if args.scenario is None and (args.d is None or args.p is None):
        raise UsageError("give --d and --p (the paper layout) or --scenario FILE")
    # the paper layout: the car starts alongside the parked row, d beside it
    opt.number("d", args.d, positive=True, hi=4000.0)
    opt.number("p", args.p, positive=True, hi=20_000.0)
    opt.plot_file("plot", getattr(args, "plot", None))
    opt.plot_file("sensors_plot", getattr(args, "sensors_plot", None))
    opt.integer("seed", args.seed, lo=0, hi=2**63 - 1)
    phase = getattr(args, "scan_phase", 0.0)
    if not (math.isfinite(phase) and 0.0 <= phase < 0.1):
        raise UsageError(f"--scan-phase must be in [0, 0.1) s, got {phase!r}")
    check_faults(args.fault)


def check_faults(specs: list[str]) -> None:
    """``--fault SPEC``: every spec parses (the one fault vocabulary of ``sim.faults``)."""
    from baliza.main import UsageError
    from baliza.sim import FaultSet, FaultSpecError

    for spec in specs:
        try:
            FaultSet.parse(spec)
        except FaultSpecError as exc:
            raise UsageError(f"--fault: {exc}") from None


def build_world(args: argparse.Namespace, table: Any) -> Any:
    """``(world, scenario, faults)`` of the options: a scenario file (``scenario`` is
    ``None``) or the paper layout; ``faults`` are the fault specs to inject: a scenario
    file's, then ``--fault``'s."""
    from baliza.main import UsageError
    from baliza.sim.scenario import read_scenario
    from baliza.verify.closedloop.world import (
        Scenario,
        paper_world,
        parse_world_options,
        vehicle_of,
    )

    try:
        extra = parse_world_options(args.world)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.scenario:
        loaded = read_scenario(args.scenario)
        return loaded.world, None, [*loaded.faults, *args.fault]
    sc = Scenario(args.d, args.p, noise=args.noise, seed=args.seed, faults=tuple(args.fault),
                  world=extra, dt=args.dt, t_max=args.t_max,
                  scan_phase=getattr(args, "scan_phase", 0.0))
    try:
        return (paper_world(sc, vehicle_of(table) if table is not None else None), sc,
                list(args.fault))
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run_and_report(args: argparse.Namespace, controller: Any, table: Any,
                   prebuilt: tuple[Any, Any, list[str]] | None = None) -> int:
    """Run ``controller`` in the world of ``args`` (or ``prebuilt``, the result of
    :func:`build_world`) and print the outcome; the caller has run
    :func:`check_numbers` on ``args``."""
    from baliza.main import UsageError
    from baliza.sim import FaultSpecError, ScenarioError, run
    from baliza.verify.closedloop.world import table_acceptance, vehicle_of

    try:
        world, sc, faults = build_world(args, table) if prebuilt is None else prebuilt
        outcome = run(
            controller, world,
            vehicle=vehicle_of(table) if table is not None else None,
            dt=args.dt, t_max=args.t_max, noise=args.noise, seed=args.seed,
            faults=faults or None,
            acceptance=table_acceptance(table) if table is not None else None,
            sensors=sc.sensors() if sc is not None else None,
        )
    except (ScenarioError, FaultSpecError) as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_INVALID
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    data = outcome.to_json()
    if sc is not None and table is not None:
        data["replay"] = sc.replay_command(args.rules)
    if args.plot or args.sensors_plot:
        from baliza.sim import plot

        if args.plot:
            plot.plot_trajectory(outcome, world, args.plot)
        if args.sensors_plot:
            plot.plot_sensors(outcome, args.sensors_plot)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(format_outcome(data, outcome))
    return EXIT_OK


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "n/a"
    return f"{v:.1f}{unit}" if isinstance(v, float) else f"{v}{unit}"


def format_outcome(data: dict[str, Any], outcome: Any) -> str:
    """A few readable lines about a run."""
    lines = [f"outcome: {data['outcome']}  (t = {_fmt(data['time_s'], ' s')})"]
    lines.append("states:  " + " -> ".join(data["states"]))
    trace = getattr(outcome, "trace", None)
    fired = ([(float(t), tid) for t, tid in zip(trace.t, trace.transition, strict=True) if tid]
             if trace is not None else [])
    if fired:
        lines.append("fired:   " + ", ".join(f"{tid} @ {t:.2f} s" for t, tid in fired))
    col = data.get("collision")
    if col:
        lines.append(f"collision with {col['obstacle']} at ({_fmt(col['point_mm'][0])}, "
                     f"{_fmt(col['point_mm'][1])}) mm, t = {_fmt(col['time_s'], ' s')}, "
                     f"in state {col['state']} after {col['last_transition']}")
    if data.get("error"):
        lines.append(f"controller error: {data['error']}")
    f = data["final"]
    lines.append(f"final:   heading {_fmt(f['heading_deg'], ' deg')}, lateral "
                 f"{_fmt(f['lateral_mm'], ' mm')}, front gap {_fmt(f['gap_front_mm'], ' mm')}, "
                 f"rear gap {_fmt(f['gap_rear_mm'], ' mm')}, "
                 f"centring {_fmt(f['centring_mm'], ' mm')}")
    clear = data.get("min_clearance_mm") or {}
    if clear:
        lines.append("clearance: " + ", ".join(f"{k} {_fmt(v, ' mm')}" for k, v in clear.items()))
    acc = data.get("acceptance")
    if acc and acc.get("criteria"):
        marks = ", ".join(f"{k} {'ok' if v else 'FAIL'}" for k, v in acc["criteria"].items())
        lines.append(f"acceptance: {'passed' if acc['passed'] else 'NOT passed'} ({marks})")
    if data.get("replay"):
        lines.append(f"replay:  {data['replay']}")
    return "\n".join(lines)
