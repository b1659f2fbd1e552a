"""Shared fixtures: the paper-virtual scenario, its network and flight data (built once)."""

from __future__ import annotations

import pytest

from mctp.scenario import save_scenario
from mctp.scenario_presets import paper_virtual


@pytest.fixture(scope="session")
def virtual_scenario():
    """The built-in paper-virtual scenario (seed 7)."""
    return paper_virtual(seed=7)


@pytest.fixture(scope="session")
def virtual_network(virtual_scenario):
    """The control network of the paper-virtual scenario."""
    from mctp.geometry.network import network_for

    return network_for(virtual_scenario)


@pytest.fixture(scope="session")
def virtual_flight_data(virtual_scenario, virtual_network):
    """All legs and matrices of the paper-virtual scenario."""
    from mctp.geometry.flight_data import FlightData

    return FlightData.compute(virtual_scenario, virtual_network)


@pytest.fixture(scope="session")
def virtual_scenario_file(virtual_scenario, tmp_path_factory):
    """The paper-virtual scenario written as TOML with its city beside it."""
    return save_scenario(virtual_scenario, tmp_path_factory.mktemp("pv") / "scenario.toml")
