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


@pytest.fixture(autouse=True, scope="session")
def _private_geometry_cache(tmp_path_factory):
    """Keep the geometry cache of the runs under test out of the user's home."""
    import os

    old = os.environ.get("MCTP_CACHE_DIR")
    os.environ["MCTP_CACHE_DIR"] = str(tmp_path_factory.mktemp("mctp-cache"))
    yield
    if old is None:
        os.environ.pop("MCTP_CACHE_DIR", None)
    else:
        os.environ["MCTP_CACHE_DIR"] = old
