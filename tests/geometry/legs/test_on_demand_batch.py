"""Legs built on demand with their searches run first, several terminals a call (probes):
the same searches, routes and legs as searched one leg at a time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from mctp.geometry.legs import sparse_legs as sparse
from mctp.geometry.legs.flight_data import FlightData
from mctp.geometry.routes import routing
from mctp.geometry.routes.routing import OnDemandRoutes
from mctp.pipeline.geometry import flight_data_for


@pytest.fixture(scope="module")
def sparse_data(virtual_scenario, virtual_network):
    """Paper-virtual with each terminal's 3 nearest legs (and 2 nearest stations) built."""
    return flight_data_for(virtual_scenario, virtual_network, nearest=3,
                              station_nearest=2, workers=1)


def _fresh(data: FlightData, bound_scale: float = 1.0) -> FlightData:
    """``data`` with a new on-demand route table (the same limits, nothing kept) and no
    legs built."""
    old = data.routes
    table = OnDemandRoutes(old.network, old.source_limit_s.copy(),
                                 old.line_bound_s * bound_scale, old.target_limit_s.copy())
    return dataclasses.replace(data, routes=table, _legs={}, routes_xyz={})


def _counting(monkeypatch) -> list:
    calls: list = []
    real = routing.dijkstra

    def counted(*args, **kwargs):
        calls.append(np.size(kwargs["indices"]))
        return real(*args, **kwargs)

    monkeypatch.setattr(routing, "dijkstra", counted)
    return calls


@pytest.mark.parametrize("name", ["time_s", "to", "alternative", "alternative_to"])
def test_a_farther_search_masked_at_a_cut_is_the_search_cut_there(virtual_network, name):
    """Searched farther, then its nodes beyond the cut masked (``inf``, -9999) as scipy's
    ``limit`` leaves them, a search has the times and predecessors of the search cut
    there, to the bit, on every link matrix: a probe's routes are those of the search at
    any limit that reaches them."""
    table = OnDemandRoutes(virtual_network, np.full(virtual_network.n_terminals,
                                                          np.inf))
    matrix = table._matrix(name)
    sources = np.arange(0, virtual_network.n_terminals, 3)
    compared = 0
    for cut in (5.0, 12.0, 25.0):
        near_t, near_p = dijkstra(matrix, directed=True, indices=sources,
                                  return_predecessors=True, limit=cut)
        for farther in (cut * 1.2, cut * 3.0, np.inf):
            far_t, far_p = dijkstra(matrix, directed=True, indices=sources,
                                    return_predecessors=True, limit=farther)
            beyond = far_t > cut
            assert beyond.any() and (~beyond).sum() > 2 * len(sources)
            far_t[beyond], far_p[beyond] = np.inf, -9999
            assert np.array_equal(far_t, near_t) and np.array_equal(far_p, near_p)
            compared += 1
    assert compared == 9


@pytest.mark.parametrize("bound_scale", [1.0, 0.6])
def test_probed_routes_are_the_routes_searched_alone(sparse_data, monkeypatch, bound_scale):
    """After :func:`~mctp.geometry.legs.sparse_legs.probe_pairs`, every estimated leg has the
    search limit, route, time and alternative route it has in a table that searches it
    alone (forwards and backwards into stations), with fewer Dijkstra calls; with the
    straight-line bounds scaled down (probes cut too short) the ladder's own searches
    find the same."""
    pairs = [tuple(p) for p in np.argwhere(sparse_data.estimated).tolist()][::7]
    alone = _fresh(sparse_data, bound_scale).routes
    probed = _fresh(sparse_data, bound_scale).routes
    assert any(alone.backwards(j) for _, j in pairs)
    assert not all(alone.backwards(j) for _, j in pairs)
    calls = _counting(monkeypatch)
    expected = {}
    for k, j in pairs:
        within = alone.within_source_limit(k, j)
        expected[k, j] = (alone.target_search_limit(k, j) if alone.backwards(j)
                          else alone.search_limit(k, j), within,
                          *alone.route_nodes(k, j),
                          alone.alternative_node_path(k, j) if within else None)
    n_alone = len(calls)
    calls.clear()
    for lo in range(0, len(pairs), 16):
        sparse.probe_pairs(probed, pairs[lo:lo + 16])
        for k, j in pairs[lo:lo + 16]:
            limit, within, nodes, t, alternative = expected[k, j]
            assert (probed.target_search_limit(k, j) if probed.backwards(j)
                    else probed.search_limit(k, j)) == limit
            assert probed.within_source_limit(k, j) == within
            got_nodes, got_t = probed.route_nodes(k, j)
            assert np.array_equal(got_nodes, nodes) and got_t == t
            if within:
                assert np.array_equal(probed.alternative_node_path(k, j), alternative)
    assert len(calls) < n_alone
    if bound_scale == 1.0:
        assert sum(calls) >= len(calls) + 5  # several terminals a call


def test_build_missing_builds_the_same_legs_with_probes(sparse_data, monkeypatch):
    """:meth:`FlightData.build_missing` with its probes builds the same legs (samples
    and route polylines, to the bit) as without them, in fewer Dijkstra calls."""
    pairs = [tuple(p) for p in np.argwhere(sparse_data.estimated).tolist()][::5]
    calls = _counting(monkeypatch)
    with_probes = _fresh(sparse_data)
    for lo in range(0, len(pairs), 9):
        with_probes.build_missing(pairs[lo:lo + 9], workers=1)
    n_probed = len(calls)
    calls.clear()
    monkeypatch.setattr(sparse, "probe_pairs", lambda table, pairs: None)
    without = _fresh(sparse_data)
    for lo in range(0, len(pairs), 9):
        without.build_missing(pairs[lo:lo + 9], workers=1)
    assert n_probed < len(calls)
    for key in pairs:
        assert np.array_equal(with_probes.routes_xyz[key], without.routes_xyz[key])
        assert np.array_equal(with_probes.leg(*key).t_s, without.leg(*key).t_s)
        assert np.array_equal(with_probes.leg(*key).xyz_m, without.leg(*key).xyz_m)
