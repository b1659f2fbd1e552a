"""Shared fixtures: the paper-virtual scenario, its network and flight data (built once)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.scenario.definition import save_scenario
from mctp.scenario.presets import paper_virtual


@pytest.fixture(scope="session")
def virtual_scenario():
    """The built-in paper-virtual scenario (seed 7)."""
    return paper_virtual(seed=7)


@pytest.fixture(scope="session")
def virtual_network(virtual_scenario):
    """The control network of the paper-virtual scenario."""
    from mctp.pipeline.geometry import network_for

    return network_for(virtual_scenario)


@pytest.fixture(scope="session")
def virtual_flight_data(virtual_scenario, virtual_network):
    """All legs and matrices of the paper-virtual scenario."""
    from mctp.pipeline.geometry import flight_data_for

    return flight_data_for(virtual_scenario, virtual_network)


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


@pytest.fixture(autouse=True, scope="session")
def _no_kernel_warmup():
    """No GA warm-up process per in-process solve (mctp.pipeline.warmup; tested on its own)."""
    import os

    old = os.environ.get("MCTP_WARMUP")
    os.environ["MCTP_WARMUP"] = "0"
    yield
    if old is None:
        os.environ.pop("MCTP_WARMUP", None)
    else:
        os.environ["MCTP_WARMUP"] = old


#: The backend matrix's settings: small, fast GA settings (a backend not listed runs on
#: its defaults), a short limit and one seed.
MATRIX_UPPER_PARAMS = {"deap": {"population": 40, "generations": 25}}
MATRIX_TIME_LIMIT_S = 2.0
MATRIX_SEED = 3


@pytest.fixture(scope="session")
def small(virtual_scenario):
    """Paper-virtual cut to its 6 most central tasks and the 3 stations nearest them, with a
    150 m separation (so that the drones' paths cross), and its flight data."""
    from mctp.pipeline.geometry import flight_data_for, network_for

    v = virtual_scenario
    x0, y0, x1, y1 = v.city.bounds
    tasks_xy = np.array([t.xyz[:2] for t in v.tasks])
    near = np.argsort(np.hypot(*(tasks_xy - [(x0 + x1) / 2, (y0 + y1) / 2]).T))[:6]
    stations_xy = np.array([s.xyz[:2] for s in v.stations])
    nearest = np.argsort(np.hypot(*(stations_xy - tasks_xy[near].mean(axis=0)).T))[:3]
    scenario = dataclasses.replace(
        v, name="matrix", tasks=tuple(v.tasks[k] for k in sorted(near)),
        stations=tuple(v.stations[k] for k in sorted(nearest)),
        conflicts=dataclasses.replace(v.conflicts, separation_m=150.0))
    return scenario, flight_data_for(scenario, network_for(scenario))


@pytest.fixture(scope="module")
def plans(small):
    """``plans(upper, lower, scenario=None)``: the memoised bilevel solve of that pair on
    :func:`small` (the backend matrix's, shared with the contract tests)."""
    memo: dict = {}

    def get(upper: str, lower: str, scenario=None):
        key = (upper, lower, scenario is not None)
        if key not in memo:
            from mctp.pipeline.bilevel import solve

            memo[key] = solve(scenario or small[0], upper=upper, lower=lower, seed=MATRIX_SEED,
                              time_limit_s=MATRIX_TIME_LIMIT_S,
                              params=MATRIX_UPPER_PARAMS.get(upper), flight_data=small[1])
        return memo[key]

    return get
