"""The compiled network build gives the links of the plain numpy reference build, exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.domain.types import NetworkSettings
from mctp.geometry.city.presets import virtual_city
from mctp.geometry.flight.kinematics import KinematicLimits
from mctp.geometry.network.control_network import (
    LinkRule,
    _candidate_links,
    build_network,
    layer_index,
    layered_points,
    rooftop_exit_points,
)
from mctp.scenario.definition import UavModel

from .network_reference import candidate_links, reference_links


def _small_case(seed: int):
    city = virtual_city(seed)
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = city.bounds
    cand = np.column_stack([rng.uniform(x0 + 30, x1 - 30, 200), rng.uniform(y0 + 30, y1 - 30, 200),
                            rng.choice([30.0, 45.0, 60.0], 200)])
    terminals = cand[city.points_clear(cand, 15.0)][:12]
    return city, terminals


@pytest.mark.parametrize("seed, spacing, neighbours", [(3, 0.0, 12), (7, 30.0, 20)])
def test_links_identical_to_the_numpy_build(seed, spacing, neighbours):
    """Candidate pairs, clear links, CSR order, lengths and times all equal the old code's."""
    city, terminals = _small_case(seed)
    limits = KinematicLimits.from_uav(UavModel())
    settings = NetworkSettings(margin_m=5.0, corner_offset_m=2.0, layer_step_m=10.0,
                               min_altitude_m=10.0, edge_spacing_m=spacing,
                               neighbours=neighbours, terminal_neighbours=60, radius_m=250.0)
    net = build_network(city, terminals, [f"t{k}" for k in range(len(terminals))], limits,
                        settings)
    points, _ = layered_points(city, 5.0, 2.0, 10.0, 10.0, spacing)
    exits = rooftop_exit_points(city, terminals, 7.0)
    nodes = np.concatenate([terminals, points, exits])
    layers = layer_index(nodes[:, 2], 10.0, 10.0)
    slope = min(limits.v_down, limits.v_up) / limits.v_horizontal
    old = candidate_links(nodes, layers, len(terminals), neighbours, 60, 250.0, slope)
    new = _candidate_links(nodes, layers, len(terminals), LinkRule(neighbours, 60, 250.0, slope))
    assert np.array_equal(old, new)
    indptr, indices, length, times = reference_links(city, nodes, old, 5.0, limits)
    assert np.array_equal(net.nodes_xyz, nodes)
    assert np.array_equal(net.indptr, indptr)
    assert np.array_equal(net.indices, indices)
    assert np.array_equal(net.length_m, length)
    assert np.array_equal(net.time_s, times)


def test_reduced_network_is_the_full_network_on_the_kept_nodes():
    """``detail_radius_m``: the full network's subgraph on :func:`detail_mask`'s nodes.

    Every link between two kept nodes is there with its length and time, no other link
    is; so a route of the full network through kept nodes only is a route of the reduced
    one (same time), and no reduced route is faster than the full one.
    """
    from scipy.sparse.csgraph import dijkstra

    from mctp.geometry.network.control_network import FAR_ROOF_QUANTILE, detail_mask

    city, terminals = _small_case(5)
    terminals = terminals[:4]
    limits = KinematicLimits.from_uav(UavModel())
    ids = [f"t{k}" for k in range(len(terminals))]
    common = NetworkSettings(neighbours=12, terminal_neighbours=60, radius_m=250.0,
                             edge_spacing_m=0.0)
    full = build_network(city, terminals, ids, limits, common)
    reduced = build_network(city, terminals, ids, limits,
                            dataclasses.replace(common, detail_radius_m=150.0))
    points, rank = layered_points(city, 5.0, 2.0, 10.0, 10.0, 0.0)
    n_exits = full.n_nodes - len(terminals) - len(points)
    is_roof = np.concatenate([np.zeros(len(terminals), bool), rank == 0, np.ones(n_exits, bool)])
    keep = detail_mask(full.nodes_xyz, is_roof, len(terminals), 150.0,
                       np.quantile(city.heights_m, FAR_ROOF_QUANTILE) + 5.0)
    assert 0.2 < keep.mean() < 0.9  # the case reduces something, and keeps something
    assert np.array_equal(reduced.nodes_xyz, full.nodes_xyz[keep])
    idx = np.flatnonzero(keep)
    for weight in ("time_s", "length_m"):
        sub = full.matrix(weight)[idx][:, idx]
        mine = reduced.matrix(weight)
        assert (sub != mine).nnz == 0
        assert np.array_equal(sub.indptr, mine.indptr)
    t = len(terminals)
    dist_full, pred = dijkstra(full.matrix(), indices=np.arange(t), return_predecessors=True)
    dist_red = dijkstra(reduced.matrix(), indices=np.arange(t))
    inside = 0
    for i in range(t):
        for j in range(t):
            assert dist_red[i, j] >= dist_full[i, j] - 1e-9
            v, path_kept = j, True
            while v != i:
                path_kept &= bool(keep[v])
                v = pred[i, v]
            if path_kept and i != j:
                inside += 1
                assert dist_red[i, j] == pytest.approx(dist_full[i, j], rel=1e-12)
    assert inside > 0


def test_detail_radius_is_a_checked_setting_in_the_cache_key(virtual_scenario):
    """``detail_radius_m``: refused below 0, written to the scenario, part of the key."""
    from mctp.errors import InputError
    from mctp.geometry.legs.geometry_cache import geometry_key
    from mctp.scenario.definition import scenario_to_dict

    with pytest.raises(InputError, match="detail_radius_m"):
        NetworkSettings(detail_radius_m=-1.0)
    reduced = dataclasses.replace(virtual_scenario, network=dataclasses.replace(
        virtual_scenario.network, detail_radius_m=300.0))
    assert scenario_to_dict(reduced)["network"]["detail_radius_m"] == 300.0
    assert geometry_key(reduced.site) != geometry_key(virtual_scenario.site)


def test_same_links_on_one_thread_or_two(monkeypatch):
    """The queries and clearance tests split over threads give the same network."""
    import mctp.geometry.network.control_network as network

    city, terminals = _small_case(11)
    limits = KinematicLimits.from_uav(UavModel())
    ids = [f"t{k}" for k in range(len(terminals))]
    monkeypatch.setattr(network, "CLEAR_CHUNK", 997)  # many chunks for the threads
    monkeypatch.setattr(network, "TASK_QUERIES", 101)  # and many query tasks
    built = []
    for workers in (1, 2):
        monkeypatch.setattr(network, "build_workers", lambda w=workers: w)
        built.append(build_network(city, terminals, ids, limits, NetworkSettings(
            edge_spacing_m=0.0, neighbours=10, terminal_neighbours=40, radius_m=200.0)))
    for name in ("nodes_xyz", "indptr", "indices", "length_m", "time_s"):
        assert np.array_equal(getattr(built[0], name), getattr(built[1], name))


def test_shared_queries_and_pipeline_give_the_reference_pairs(monkeypatch):
    """Rows sharing queries (by position or by site label), many small query tasks, and
    the compiled step with its query or deferred behind the other queries: the
    reference's pairs."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    import mctp.geometry.network.control_network as network

    city, terminals = _small_case(3)
    points, _, corner = network.layered_corner_points(city, 5.0, 2.0, 10.0, 10.0, 0.0)
    exits = rooftop_exit_points(city, terminals, 7.0)
    nodes = np.concatenate([terminals, points, exits])
    n_t, n_c = len(terminals), int(corner.max()) + 1
    sites = np.concatenate([n_c + np.arange(n_t), corner, n_c + n_t + np.arange(len(exits))])
    assert len(np.unique(sites)) < len(sites)  # some rows do share a query
    layers = layer_index(nodes[:, 2], 10.0, 10.0)
    args = (nodes, layers, len(terminals), 12, 60, 250.0, 0.3)
    expected = candidate_links(*args)
    rule = LinkRule(*args[3:])
    monkeypatch.setattr(network, "TASK_QUERIES", 37)
    monkeypatch.setattr(network, "LOOKAHEAD_BYTES", 1)  # two stages ahead
    never = threading.Event()  # the kernels "still loading": every compiled step deferred
    with ThreadPoolExecutor(2) as pool:
        for kwargs in ({}, {"sites": sites}, {"ready": never}, {"sites": sites, "pool": pool}):
            first, second = network._candidate_pairs(*args[:3], rule, **kwargs)
            assert np.array_equal(np.column_stack([first, second]), expected), kwargs


def test_warm_kernels_load_what_the_build_calls():
    """:func:`warm_kernels` calls each kernel with the types a build passes: after both,
    every kernel has one compiled signature (a mismatch would compile a second one, and
    the warm-up would load code the build does not use)."""
    from mctp.geometry import prism_clearance
    from mctp.geometry.network import network_kernels
    from mctp.geometry.network.control_network import warm_kernels

    city, terminals = _small_case(7)
    warm_kernels()
    build_network(city, terminals, [f"t{k}" for k in range(len(terminals))],
                  KinematicLimits.from_uav(UavModel()),
                  NetworkSettings(edge_spacing_m=0.0, neighbours=8, terminal_neighbours=20,
                                  radius_m=200.0, detail_radius_m=150.0))
    for kernel in (network_kernels.query_pairs, network_kernels.unique_pairs,
                   network_kernels.pairs_to_csr, network_kernels.csr_link_costs,
                   prism_clearance.grid_pairs_clear):
        assert len(kernel.signatures) == 1, (kernel, kernel.signatures)


def test_pairs_clear_agrees_with_segments_clear():
    """The build's clearance kernel gives :meth:`PrismIndex.segments_clear`'s answers on
    random segments, axis-parallel ones and ones ending on grid-cell lines, in random
    order and sorted by their first end (as the build passes them: consecutive segments
    share an end and often a blocker, which the kernel tests first)."""
    city = virtual_city(5)
    index = city.prism_index(5.0)
    rng = np.random.default_rng(4)
    x0, y0, x1, y1 = city.bounds
    n = 20_000
    xyz = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n),
                           rng.uniform(0.0, 1.3 * city.heights_m.max(), n)])
    gx, gy, cell = index.grid[:3]
    xyz[:2000, 0] = gx + cell * rng.integers(0, 20, 2000)  # on cell lines
    xyz[2000:4000, 1] = gy + cell * rng.integers(0, 20, 2000)
    first = rng.integers(0, n, 3 * n)
    second = np.where(rng.random(3 * n) < 0.5, rng.integers(0, n, 3 * n),
                      (first + rng.integers(1, 40, 3 * n)) % n)
    xyz[second[:5000], 0] = xyz[first[:5000], 0]  # axis-parallel segments
    xyz[second[5000:10000], 1] = xyz[first[5000:10000], 1]
    expected = index.segments_clear(xyz[first], xyz[second])
    assert 0.05 < expected.mean() < 0.95
    assert np.array_equal(index.pairs_clear(xyz, first, second), expected)
    order = np.lexsort((second, first))
    blocked_after_blocked = ~expected[order][1:] & ~expected[order][:-1]
    assert blocked_after_blocked.mean() > 0.1
    assert np.array_equal(index.pairs_clear(xyz, first[order], second[order]),
                          expected[order])


@pytest.mark.parametrize("sectors", [0, 8])
def test_other_sector_counts_give_the_reference_pairs(sectors):
    """No sector links (the one-query-per-row path) and 8 sectors: the reference's pairs."""
    city, terminals = _small_case(3)
    points, _ = layered_points(city, 5.0, 2.0, 10.0, 10.0, 0.0)
    nodes = np.concatenate([terminals, points, rooftop_exit_points(city, terminals, 7.0)])
    args = (nodes, layer_index(nodes[:, 2], 10.0, 10.0), len(terminals), 12, 60, 250.0, 0.3)
    rule = LinkRule(*args[3:], sectors=sectors)
    assert np.array_equal(_candidate_links(*args[:3], rule),
                          candidate_links(*args, sectors=sectors))


def test_points_clear_nearby_agrees_with_points_clear():
    """:meth:`City.points_clear_nearby` (the rooftop exits' test) gives
    :meth:`City.points_clear`'s answers: on random points, and on the vertices of the
    inflated footprints (exactly on their boundary), at and below the raised roofs."""
    import shapely

    city = virtual_city(5)
    rng = np.random.default_rng(8)
    x0, y0, x1, y1 = city.bounds
    for margin in (0.5, 3.5, 5.0):
        polys, roofs, _ = city.inflated(margin)
        edge_xy = shapely.get_coordinates(shapely.get_exterior_ring(polys[:40]))
        heights = np.repeat(roofs[:40], shapely.get_num_coordinates(
            shapely.get_exterior_ring(polys[:40])))
        xyz = np.concatenate([
            np.column_stack([rng.uniform(x0, x1, 3000), rng.uniform(y0, y1, 3000),
                             rng.uniform(0.0, 1.2 * city.heights_m.max(), 3000)]),
            np.column_stack([edge_xy, heights]),
            np.column_stack([edge_xy, heights + 1e-9])])
        expected = city.points_clear(xyz, margin)
        assert 0.05 < expected.mean() < 0.95
        assert not expected[3000:3000 + len(edge_xy)].any()  # on the boundary: not clear
        assert np.array_equal(city.points_clear_nearby(xyz, margin), expected)
