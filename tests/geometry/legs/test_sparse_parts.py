"""Parts of sparse flight data: backward searches, on-demand route limits, packed legs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from mctp.geometry.flight.kinematics import KinematicLimits
from mctp.geometry.flight.trajectory import Trajectory
from mctp.geometry.legs.leg_store import PackedLegs
from mctp.geometry.routes.near_routes import disconnected_pair, straight_time_s
from mctp.geometry.routes.routing import OnDemandRoutes, RouteTable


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
    table = OnDemandRoutes(virtual_network, np.full(t, np.inf), line, into)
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
    again = OnDemandRoutes(virtual_network, np.full(t, np.inf), line, into)
    for k, j in reversed(pairs):
        assert np.array_equal(again.node_path(k, j), paths[(k, j)])
        assert len(again.alternative_node_path(k, j)) >= 2


def test_on_demand_routes_do_not_depend_on_what_was_asked_before(virtual_network):
    """A route from an on-demand table with source limits is the same in any order."""
    t = virtual_network.n_terminals
    pairs = [(0, 5), (0, t - 1), (3, 1), (3, t - 2), (0, 5)]
    limits = np.full(t, 20.0)
    first = OnDemandRoutes(virtual_network, limits)
    paths = [first.node_path(k, j) for k, j in pairs]
    other = OnDemandRoutes(virtual_network, limits)
    for (k, j), path in reversed(list(zip(pairs, paths, strict=True))):
        assert np.array_equal(other.node_path(k, j), path)
        assert other.time(k, j) == pytest.approx(RouteTable.compute(
            virtual_network).time(k, j), abs=1e-9)


def test_a_boxed_in_terminal_is_named(virtual_network):
    """A terminal no route reaches is named as the pair's target."""
    matrix = virtual_network.matrix("time_s").tolil()
    matrix[:, 2] = 0.0  # nothing leads into terminal 2 any more
    csr = matrix.tocsr()
    csr.eliminate_zeros()
    cut = dataclasses.replace(virtual_network, indptr=csr.indptr.astype(np.int64),
                              indices=csr.indices.astype(np.int32), time_s=csr.data,
                              length_m=csr.data.copy())
    assert disconnected_pair(cut)[1] == 2
    assert disconnected_pair(virtual_network) is None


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


def test_cut_searches_keep_the_routes_they_reach(virtual_network):
    """A search cut short of its limit and kept as the search at the limit (forwards,
    backwards and on the alternative weights) has the full search's times and
    predecessors wherever it reaches; an alternative route beyond its cut is searched
    in full."""
    t = virtual_network.n_terminals
    terminals = [0, 3, t - 1]
    full = OnDemandRoutes(virtual_network, np.full(t, np.inf))
    cut = OnDemandRoutes(virtual_network, np.full(t, np.inf))
    for back in (False, True):
        for alternative in (False, True):
            many = (OnDemandRoutes.search_many_to if back else OnDemandRoutes.search_many)
            many(full, terminals, 60.0, alternative=alternative)
            many(cut, terminals, 60.0, alternative=alternative, cut=25.0)
            for k in terminals:
                if back:
                    whole = full.search_to(k, 60.0, alternative)
                    part = cut.search_to(k, 60.0, alternative)
                    times = full.search_to(k, 60.0)[0]
                else:
                    key = (k, 60.0, "alternative") if alternative else (k, 60.0)
                    whole, part = full._rows[key], cut._rows[key]
                    times = full.search(k, 60.0)[0]
                whole_pred = whole if alternative else whole[1]
                part_pred = part if alternative else part[1]
                reached = part_pred >= 0
                assert reached.sum() > 1 and (~reached & (whole_pred >= 0)).any()
                assert np.array_equal(part_pred[reached], whole_pred[reached])
                if not alternative:
                    assert np.array_equal(part[0][reached], times[reached])
    # a route beyond the alternative cut: searched again in full, the same route
    limits = np.full(t, 60.0)
    near = OnDemandRoutes(virtual_network, limits)
    far = OnDemandRoutes(virtual_network, limits)
    far.search_many([0], 60.0, alternative=True, cut=1.0)
    for j in range(1, t):
        if np.isfinite(near.time(0, j)) and near.within_source_limit(0, j):
            assert np.array_equal(far.alternative_node_path(0, j),
                                  near.alternative_node_path(0, j))


def test_reversed_matrices_share_links_and_equal_transposes(virtual_network):
    """The reversed link matrices are the transposes of the forward ones, with one set
    of index arrays for both weights."""
    table = OnDemandRoutes(virtual_network, np.full(virtual_network.n_terminals, 1.0))
    for forward, backward in (("time_s", "to"), ("alternative", "alternative_to")):
        a, b = table._matrix(forward).T.tocsr(), table._matrix(backward)
        assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
        assert np.array_equal(a.data, b.data)
    assert np.shares_memory(table._matrix("to").indices,
                            table._matrix("alternative_to").indices)


def test_compiled_smoothing_passes_match_the_python_passes(virtual_flight_data):
    """Smoothing with a prism index (every pass compiled) gives the arrays that the
    Python passes give with the same clearance test."""
    from mctp.geometry.flight.smoothing import smooth_samples

    index = virtual_flight_data.city.prism_index(virtual_flight_data.routes.network.margin_m)

    class RangesOnly:  # the clearance test without grid_args: the Python passes
        def __call__(self, points):
            return index(points)

        def ranges_clear(self, xyz, first, last):
            return index.ranges_clear(xyz, first, last)

    pairs = virtual_flight_data.built_pairs()[::7]
    for k, j in pairs:
        route = virtual_flight_data.route_xyz(k, j)
        for tangent in (20.0, 60.0):  # long tangents: arcs blocked, halved, kept sharp
            fast = smooth_samples(route, index, tangent, 1.0, 3, 20.0)
            slow = smooth_samples(route, RangesOnly(), tangent, 1.0, 3, 20.0)
            for a, b in zip(fast, slow, strict=True):
                assert np.array_equal(a, b)


def test_near_outline_edges_are_those_whose_boxes_meet():
    """The compiled box scan returns the edges whose boxes meet the query box, in
    order (touching counts), as an STRtree query of the boxes does."""
    import shapely

    from mctp.geometry.routes.route_refine import edges_meeting

    rng = np.random.default_rng(3)
    edges = np.round(rng.uniform(0, 100, (400, 4)))  # integer ends: many touching boxes
    edges[::9, 2] = edges[::9, 0]  # and vertical edges (boxes of zero width)
    boxes = np.column_stack([np.minimum(edges[:, 0], edges[:, 2]),
                             np.minimum(edges[:, 1], edges[:, 3]),
                             np.maximum(edges[:, 0], edges[:, 2]),
                             np.maximum(edges[:, 1], edges[:, 3])])
    tree = shapely.STRtree(shapely.box(*boxes.T))
    for _ in range(50):
        x0, y0 = np.round(rng.uniform(0, 90, 2))
        x1, y1 = x0 + np.round(rng.uniform(0, 30)), y0 + np.round(rng.uniform(0, 30))
        expected = edges[np.sort(tree.query(shapely.box(x0, y0, x1, y1)))]
        assert np.array_equal(edges_meeting(edges, boxes, x0, y0, x1, y1), expected)


def test_shared_samples_give_back_what_was_put():
    """Samples put into shared memory come back as they were; a put that does not fit
    is declined."""
    from mctp.geometry.legs.sparse_legs import SharedSamples

    room = SharedSamples(10)
    a, b = np.arange(4.0), np.arange(12.0).reshape(4, 3)
    first = room.put(a, b)
    second = room.put(a + 1, b + 1)
    assert (first, second) == (0, 4)
    assert room.put(np.zeros(3), np.zeros((3, 3))) is None
    t_s, xyz_m = room.get(second, 4)
    assert np.array_equal(t_s, a + 1) and np.array_equal(xyz_m, b + 1)


def test_refiner_outlines_are_every_offset_ring_edge(virtual_scenario):
    """The refiner's outline edges: each ring of the offset footprints (simplified, as
    the network's corners, then unsimplified), vertex to next, closing back."""
    import shapely

    from mctp.geometry.routes.routing import RouteRefiner

    city, settings = virtual_scenario.city, virtual_scenario.network
    offset = settings.margin_m + settings.corner_offset_m
    refiner = RouteRefiner.for_city(city, settings.margin_m, settings.corner_offset_m,
                                    KinematicLimits.from_uav(virtual_scenario.uav))
    footprints = np.array(city.footprints, dtype=object)
    expected = []
    for polys in (shapely.simplify(footprints, 0.5), footprints):
        for poly in shapely.buffer(polys, offset, join_style="mitre", mitre_limit=2.0):
            ring = np.asarray(poly.exterior.coords)[:-1]
            expected.append(np.column_stack([ring, np.roll(ring, -1, axis=0)]))
    assert np.array_equal(refiner.outline_edges, np.concatenate(expected))


def test_ranges_clear_agrees_with_the_brute_force(virtual_scenario):
    """A polyline range is clear exactly when each of its segments is, by the
    box-prefiltered test against every building (short wiggly ranges around the
    buildings' corners, low and high: near some buildings, near none)."""
    from mctp.geometry.prism_clearance import segments_clear_brute

    city = virtual_scenario.city
    index = city.prism_index(5.0)
    rng = np.random.default_rng(5)
    corners = np.concatenate([np.asarray(f.exterior.coords)[:-1] for f in city.footprints])
    pieces, first, last = [], [], []
    start = 0
    for _ in range(600):
        n = int(rng.integers(2, 12))
        base = corners[rng.integers(len(corners))] + rng.normal(0.0, 8.0, 2)
        xy = base + np.cumsum(rng.normal(0.0, 1.5, (n, 2)), axis=0)
        z = rng.uniform(0.0, 1.3 * city.heights_m.max(), 1) + np.cumsum(rng.normal(0, 1, n))
        pieces.append(np.column_stack([xy, z]))
        first.append(start)
        last.append(start + n - 1)
        start += n
    xyz = np.concatenate(pieces)
    fast = index.ranges_clear(xyz, np.array(first), np.array(last))
    seg = segments_clear_brute(xyz[:-1], xyz[1:], index.boxes, index.edges, index.offsets,
                               index.roofs, index.margin_m)
    expected = np.array([seg[lo:hi].all() for lo, hi in zip(first, last, strict=True)])
    assert 50 < expected.sum() < 550  # both kinds are there
    assert np.array_equal(fast, expected)


def test_jobs_searched_together_run_one_call_per_limit_and_keep_their_routes(
        virtual_scenario, virtual_network, monkeypatch):
    """:func:`~mctp.geometry.legs.sparse_legs.search_jobs` runs fewer Dijkstra calls than
    there are jobs (each job has two searches: its routes and its alternative routes),
    and every job keeps the limit and the routes (and alternative routes) it gets
    searched alone."""
    from mctp.geometry.legs import sparse_legs as sparse
    from mctp.geometry.routes import routing
    from mctp.geometry.routes.near_routes import FIRST_LIMIT_FACTOR, FIRST_LIMIT_PLUS_S

    limits = KinematicLimits.from_uav(virtual_scenario.uav)
    line = straight_time_s(np.array([t.xyz for t in virtual_scenario.terminals]), limits)
    t, n_s = virtual_network.n_terminals, len(virtual_scenario.stations)
    build, _ = sparse.legs_to_build(line, n_s, 4, 2, calibration_legs=0)
    jobs = sparse.leg_jobs(build, line, n_s, FIRST_LIMIT_FACTOR, FIRST_LIMIT_PLUS_S)[:24]
    assert any(job.backwards for job in jobs) and not all(job.backwards for job in jobs)

    def table():
        return OnDemandRoutes(virtual_network, np.full(t, np.inf), line,
                                    np.r_[np.ones(n_s), np.full(t - n_s, np.inf)])

    calls = []
    real = routing.dijkstra

    def counted(*args, **kwargs):
        calls.append(kwargs["limit"])
        return real(*args, **kwargs)

    monkeypatch.setattr(routing, "dijkstra", counted)
    together = table()
    found = sparse.search_jobs(together, jobs)
    monkeypatch.setattr(routing, "dijkstra", real)
    with pytest.raises(ValueError, match="need a cut"):  # else one limit cuts the other
        table().search_many([0, 1], [10.0, 20.0])
    assert len(calls) < len(jobs)  # routes and alternative routes: two searches a job
    for job, limit in zip(jobs, found, strict=True):
        alone = table()
        assert sparse.search_jobs(alone, [job]) == [limit]
        for routes in (together, alone):
            (routes.target_limit_s if job.backwards else routes.source_limit_s)[
                job.terminal] = limit
        for k, j in job.pairs.tolist():
            assert np.array_equal(together.route_nodes(k, j)[0], alone.route_nodes(k, j)[0])
            assert together.time(k, j) == alone.time(k, j)
            assert np.array_equal(together.alternative_node_path(k, j),
                                  alone.alternative_node_path(k, j))


def test_call_groups_cover_each_search_once_within_its_limit():
    """:func:`~mctp.geometry.legs.sparse_legs.call_groups` puts every search in one call,
    never cuts a call beyond a member's limit, merges searches with close cuts and
    keeps a short search out of a far call."""
    from mctp.geometry.legs.sparse_legs import call_groups

    cuts = [50.0, 52.0, 51.0, 5.0, 120.0, 49.0]
    limits = [60.0, 60.0, 51.5, 60.0, 140.0, 60.0]
    groups = call_groups(cuts, limits)
    assert sorted(i for g in groups for i in g) == list(range(len(cuts)))
    for group in groups:
        assert max(cuts[i] for i in group) <= min(limits[i] for i in group)
    where = {i: n for n, g in enumerate(groups) for i in g}
    assert where[0] == where[5]  # 49 and 50 s: one call
    assert where[2] != where[1]  # 52 s would search beyond the 51.5 s limit of one
    assert where[3] != where[0] and where[4] != where[1]  # 5 s, 120 s: calls of their own
    assert call_groups([], []) == []
