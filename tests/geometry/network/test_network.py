"""The control network: collision-free links, reachability, link times, io."""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import connected_components

from mctp.geometry.network.control_network import ControlNetwork
from tests.geometry.city.test_city import sampled_clear


def test_sampled_links_are_collision_free(virtual_scenario, virtual_network):
    """A random sample of links keeps the margin under an independent sampled test."""
    net = virtual_network
    src, dst = net.link_endpoints()
    rng = np.random.default_rng(1)
    pick = rng.choice(net.n_links, size=300, replace=False)
    for k in pick:
        a, b = net.nodes_xyz[src[k]], net.nodes_xyz[dst[k]]
        assert sampled_clear(virtual_scenario.city, a, b, net.margin_m - 1e-6), (a, b)


def test_terminals_mutually_reachable(virtual_network):
    """Every terminal reaches every other (one strongly connected component)."""
    n_comp, labels = connected_components(virtual_network.matrix(), directed=True,
                                          connection="strong")
    t = virtual_network.n_terminals
    assert len(set(labels[:t].tolist())) == 1


def test_link_times_respect_speed_limits(virtual_scenario, virtual_network):
    """No link time is below its length over the speed limits, per direction."""
    net = virtual_network
    uav = virtual_scenario.uav
    src, dst = net.link_endpoints()
    d = net.nodes_xyz[dst] - net.nodes_xyz[src]
    horizontal = np.hypot(d[:, 0], d[:, 1]) / uav.v_horizontal
    vertical = np.where(d[:, 2] > 0, d[:, 2] / uav.v_up, -d[:, 2] / uav.v_down)
    assert (net.time_s >= np.maximum(horizontal, vertical) - 1e-9).all()
    assert np.allclose(net.length_m, np.linalg.norm(d, axis=1))
    # descending is slower than climbing: the directed times differ
    assert (net.time_s != net.matrix().T.tocsr()[src, dst].A1).any()


def test_network_size_and_terminals(virtual_scenario, virtual_network):
    """The terminals come first, in scenario order, and the network is of sensible size."""
    net = virtual_network
    assert net.terminal_ids == virtual_scenario.terminal_ids
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    assert np.allclose(net.nodes_xyz[: net.n_terminals], xyz)
    assert 1_000 < net.n_nodes < 50_000
    assert net.n_links > 10 * net.n_nodes


def test_npz_round_trip_and_networkx(virtual_network, tmp_path):
    """The .npz cache and the networkx export keep every node and link."""
    net = virtual_network
    loaded = ControlNetwork.load(net.save(tmp_path / "net.npz"))
    assert loaded.terminal_ids == net.terminal_ids
    for name in ("nodes_xyz", "indptr", "indices", "length_m", "time_s"):
        assert np.array_equal(getattr(loaded, name), getattr(net, name))
    graph = net.to_networkx()
    assert graph.number_of_nodes() == net.n_nodes
    assert graph.number_of_edges() == net.n_links


def test_sector_links_are_nearest_per_direction():
    """Direction links join each point to its nearest neighbour in every angular sector."""
    from scipy.spatial import cKDTree

    from mctp.geometry.network.control_network import _sector_links

    rng = np.random.default_rng(0)
    nodes = np.column_stack([rng.uniform(0, 200, (120, 2)), np.zeros(120)])
    rows = np.arange(120)
    pairs = _sector_links(nodes, rows, cKDTree(nodes[:, :2]), rows, 119, 8, 1e9)
    for p in range(0, 120, 7):
        delta = nodes[:, :2] - nodes[p, :2]
        dist = np.hypot(*delta.T)
        sector = np.minimum(((np.arctan2(delta[:, 1], delta[:, 0]) + np.pi)
                             / (2 * np.pi) * 8).astype(int), 7)
        expect = {int(np.flatnonzero(others)[np.argmin(dist[others])])
                  for s in range(8) if (others := (sector == s) & (dist > 0)).any()}
        assert set(pairs[pairs[:, 0] == p, 1].tolist()) == expect


def test_scenario_check_refuses_the_first_bad_terminal_as_before(virtual_scenario):
    """The batched check behind :meth:`Scenario.check_against_city` gives, point by point,
    :meth:`City.building_at`'s verdict (with and without the margin), and a scenario with
    a bad terminal still gets the per-terminal message: the first bad one, its first test."""
    import dataclasses

    import pytest
    import shapely

    from mctp.errors import InputError
    from mctp.pipeline.geometry import network_for

    city = virtual_scenario.city
    margin = virtual_scenario.network.margin_m
    rng = np.random.default_rng(2)
    x0, y0, x1, y1 = city.bounds
    xyz = np.column_stack([rng.uniform(x0, x1, 400), rng.uniform(y0, y1, 400),
                           rng.uniform(0.0, 1.2 * city.heights_m.max(), 400)])
    for m in (0.0, margin):
        expected = [city.building_at(p, m) is None for p in xyz]
        assert 0 < sum(expected) < len(xyz)
        assert city.points_clear(xyz, m).tolist() == expected
    virtual_scenario.check_against_city()  # the preset is clear
    poly = city.footprints[3]
    edge = shapely.get_coordinates(poly.exterior)[0]
    ring = shapely.Point(edge).buffer(margin / 2).difference(poly.buffer(0.1))
    near = ring.representative_point()  # outside the building, within its margin
    tasks = list(virtual_scenario.tasks)
    tasks[4] = dataclasses.replace(tasks[4], xyz=(near.x, near.y, 0.5 * city.heights_m[3]))
    tasks[6] = dataclasses.replace(tasks[6], xyz=(x1 + 10.0, y0 + 10.0, 20.0))
    bad = dataclasses.replace(virtual_scenario, tasks=tuple(tasks))
    with pytest.raises(InputError, match=rf"tasks\[4\] \(id '{tasks[4].id}'\): xyz .* is "
                       rf"within the {margin:g} m safety margin .* of building '{city.ids[3]}'"):
        network_for(bad)
