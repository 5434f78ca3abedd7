"""Shared fixtures for the simulator tests."""

from __future__ import annotations

import pytest

from baliza.sim import VehicleParams, World


@pytest.fixture
def veh() -> VehicleParams:
    return VehicleParams()


@pytest.fixture
def paper_world(veh: VehicleParams) -> World:
    """d = 65 mm (0.25 W), p = 900 mm, kerb 50 mm beyond the parked cars."""
    return World.paper(65.0, 900.0, vehicle=veh, kerb_gap=50.0)
