"""Replay in the closed-loop simulator: one noise-free run of the table on the paper's
world at ``(d, p)``, reported beside a witness or a boundary point (never a verdict)."""

from __future__ import annotations

from typing import Any

from baliza.verify.geometry.spec import Spec


def simulate(sp: Spec, d: float, p: float) -> dict[str, Any]:
    """One noise-free closed-loop run of the table on the paper's world."""
    try:
        from baliza.fsm.engine import TableController
        from baliza.sim import VehicleParams, World, run
    except ImportError as exc:  # pragma: no cover - the simulator is part of the package
        return {"outcome": "unavailable", "reason": str(exc)}
    k = sp.table.constants
    try:
        kw: dict[str, float] = {n: float(k[n]) for n in ("W", "L", "l", "b", "theta_max")}
        if "v_max" in k:
            kw["v_max"] = float(k["v_max"])
        veh = VehicleParams(**kw)
        world = World.paper(d, p, vehicle=veh, kerb_gap=sp.cfg.kerb_gap)
        out = run(TableController(sp.table, record=False), world, noise=False, record=False)
    except Exception as exc:  # noqa: BLE001 - report, do not crash the verdicts
        return {"outcome": "error", "reason": f"{type(exc).__name__}: {exc}"}
    j = out.to_json()
    return {
        "outcome": j["outcome"],
        "collision_with": None if out.collision is None else out.collision.obstacle,
        "collision_state": None if out.collision is None else out.collision.state,
        "min_clearance": j["min_clearance_mm"],
        "states": j["states"],
        "final": j["final"],
    }
