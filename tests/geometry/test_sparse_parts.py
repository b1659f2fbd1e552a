"""Parts of sparse flight data: backward searches, on-demand route limits, packed legs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from mctp.errors import InputError
from mctp.geometry.kinematics import KinematicLimits
from mctp.geometry.leg_store import PackedLegs
from mctp.geometry.near_routes import check_connected, straight_time_s
from mctp.geometry.routing import RouteTable
from mctp.geometry.trajectory import Trajectory


def test_routes_searched_backwards_are_shortest_and_flyable(virtual_scenario,
                                                            virtual_network):
    """Routes into a terminal searched backwards from it have the full Dijkstra's times,
    run along links from source to target, and do not depend on what was asked before."""
    limits = KinematicLimits.from_uav(virtual_scenario.uav)
    line = straight_time_s(np.array([t.xyz for t in virtual_scenario.terminals]), limits)
    t = virtual_network.n_terminals
    full = dijkstra(virtual_network.matrix("time_s"), directed=True,
                    indices=np.arange(t))[:, :t]
    assert (full >= line - 1e-9).all()  # the straight line bounds every route
    into = np.full(t, np.inf)
    into[:3] = 15.0  # routes into terminals 0-2 backwards, cut at 15 s (then the ladder)
    table = RouteTable.on_demand(virtual_network, np.full(t, np.inf), line, into)
    assert table.backwards(1) and not table.backwards(3)
    matrix = virtual_network.matrix("time_s")
    pairs = [(k, j) for j in range(3) for k in range(t) if k != j]
    paths = {}
    for k, j in pairs:
        assert table.time(k, j) == pytest.approx(full[k, j], rel=1e-12, abs=1e-9)
        path = table.node_path(k, j)
        assert path[0] == k and path[-1] == j
        assert sum(matrix[a, b] for a, b in zip(path[:-1], path[1:], strict=True)) == \
            pytest.approx(full[k, j], rel=1e-9)
        paths[(k, j)] = path
    again = RouteTable.on_demand(virtual_network, np.full(t, np.inf), line, into)
    for k, j in reversed(pairs):
        assert np.array_equal(again.node_path(k, j), paths[(k, j)])
        assert len(again.alternative_node_path(k, j)) >= 2


def test_on_demand_routes_do_not_depend_on_what_was_asked_before(virtual_network):
    """A route from an on-demand table with source limits is the same in any order."""
    t = virtual_network.n_terminals
    pairs = [(0, 5), (0, t - 1), (3, 1), (3, t - 2), (0, 5)]
    limits = np.full(t, 20.0)
    first = RouteTable.on_demand(virtual_network, limits)
    paths = [first.node_path(k, j) for k, j in pairs]
    other = RouteTable.on_demand(virtual_network, limits)
    for (k, j), path in reversed(list(zip(pairs, paths, strict=True))):
        assert np.array_equal(other.node_path(k, j), path)
        assert other.time(k, j) == pytest.approx(RouteTable.compute(
            virtual_network).time(k, j), abs=1e-9)


def test_a_boxed_in_terminal_is_named(virtual_network):
    """A terminal no route reaches gives one line naming it."""
    matrix = virtual_network.matrix("time_s").tolil()
    matrix[:, 2] = 0.0  # nothing leads into terminal 2 any more
    csr = matrix.tocsr()
    csr.eliminate_zeros()
    cut = dataclasses.replace(virtual_network, indptr=csr.indptr.astype(np.int64),
                              indices=csr.indices.astype(np.int32), time_s=csr.data,
                              length_m=csr.data.copy())
    with pytest.raises(InputError, match=f"to '{virtual_network.terminal_ids[2]}'"):
        check_connected(cut, "x.toml")
    check_connected(virtual_network, "x.toml")


def test_packed_legs_give_back_the_trajectories():
    """Packed legs are the trajectories they were made from; added ones are kept too."""
    rng = np.random.default_rng(0)
    legs = [Trajectory(np.cumsum(rng.uniform(0.1, 1.0, n)), rng.normal(size=(n, 3)))
            for n in (2, 5, 3)]
    packed = PackedLegs.from_legs([(0, 1), (1, 2), (2, 0)], legs)
    assert (1, 2) in packed and (2, 1) not in packed and len(packed) == 3
    assert np.array_equal(packed[(1, 2)].xyz_m, legs[1].xyz_m)
    extra = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 3)))
    packed[(2, 1)] = extra
    assert len(packed) == 4 and sorted(packed) == [(0, 1), (1, 2), (2, 0), (2, 1)]
    pairs, offsets, t_s, xyz_m = packed.packed()
    again = PackedLegs(pairs, offsets, t_s, xyz_m)
    for key in packed:
        assert np.array_equal(again[key].t_s, packed[key].t_s)
        assert np.array_equal(again[key].xyz_m, packed[key].xyz_m)
