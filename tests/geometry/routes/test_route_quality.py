"""Route quality of the default network against a 4x denser reference on paper-virtual."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.geometry.network.control_network import denser_settings, merge_networks
from mctp.pipeline.geometry import lazy_flight_data_for, network_for


def test_routes_within_two_percent_of_denser_reference(virtual_scenario, virtual_network):
    """Every terminal pair's route time is within 2% of a 4x denser network's."""
    dense_scenario = dataclasses.replace(
        virtual_scenario, network=denser_settings(virtual_scenario.network))
    reference = merge_networks(virtual_network, network_for(dense_scenario))
    assert reference.n_nodes > 3 * virtual_network.n_nodes
    base = lazy_flight_data_for(virtual_scenario, virtual_network).route_time_s
    # the reference holds every base route; refinement may still favour either one
    ref = np.minimum(lazy_flight_data_for(virtual_scenario, reference).route_time_s, base)
    off = ~np.eye(len(base), dtype=bool)
    ratio = base[off] / ref[off]
    assert off.sum() == 3540
    worst = np.unravel_index(np.argmax(np.where(off, base / np.where(off, ref, 1.0), 0.0)),
                             base.shape)
    assert ratio.max() <= 1.02, (ratio.max(), [virtual_scenario.terminal_ids[k] for k in worst])
    assert ratio.mean() < 1.002
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    d = xyz[None] - xyz[:, None]
    bound = np.maximum(np.hypot(d[..., 0], d[..., 1]) / 15.0,
                       np.where(d[..., 2] > 0, d[..., 2] / 6.0, -d[..., 2] / 2.0))
    assert (base[off] >= bound[off] - 1e-9).all()


def test_refined_routes_clear_and_never_slower(virtual_scenario, virtual_network):
    """Every route polyline keeps the margin, joins its terminals and beats the network."""
    from mctp.geometry.routes.routing import polyline_time_s
    from tests.geometry.city.test_city import sampled_clear

    data = lazy_flight_data_for(virtual_scenario, virtual_network)
    city, margin = virtual_scenario.city, virtual_network.margin_m
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    network_time = data.routes.terminal_time_s
    rng = np.random.default_rng(2)
    sampled = {tuple(p) for p in rng.integers(0, data.n_terminals, (60, 2)) if p[0] != p[1]}
    for (k, j), route in data.routes_xyz.items():
        assert np.allclose(route[0], xyz[k]) and np.allclose(route[-1], xyz[j])
        assert city.segments_clear(route[:-1], route[1:], margin).all(), (k, j)
        t = polyline_time_s(route, data.limits)
        assert t == pytest.approx(data.route_time_s[k, j], abs=1e-9)
        assert t <= network_time[k, j] + 1e-9
        if (k, j) in sampled:
            assert all(sampled_clear(city, a, b, margin - 1e-6)
                       for a, b in zip(route[:-1], route[1:], strict=True)), (k, j)


def test_shortest_via_segment_matches_sampling():
    """The closed-form point of a segment minimising |xa| + |xb| beats dense sampling."""
    from mctp.geometry.routes.route_refine import shortest_via

    rng = np.random.default_rng(4)
    for _ in range(200):
        a, b, c0, c1 = rng.uniform(-50, 50, (4, 2))
        x = np.array(shortest_via(*a, *b, *c0, *c1))
        s = np.linspace(0.0, 1.0, 2001)[:, None]
        pts = c0 + s * (c1 - c0)
        sampled = (np.hypot(*(pts - a).T) + np.hypot(*(pts - b).T)).min()
        assert np.hypot(*(x - a)) + np.hypot(*(x - b)) <= sampled + 1e-9
        assert np.hypot(*np.subtract(x, c0)) + np.hypot(*np.subtract(x, c1)) == \
            pytest.approx(np.hypot(*(c1 - c0)))


def test_polish_altitudes_lowers_time_and_stays_clear(virtual_scenario):
    """Height polishing of a stepped route over open ground spreads its descent."""
    from mctp.geometry.flight.kinematics import KinematicLimits
    from mctp.geometry.routes.route_refine import Speeds, polish_altitudes, polyline_time
    from mctp.geometry.routes.routing import RouteRefiner

    limits = KinematicLimits.from_uav(virtual_scenario.uav)
    refiner = RouteRefiner.for_city(virtual_scenario.city, 5.0, 2.0, limits)
    x0, y0, x1, y1 = virtual_scenario.city.bounds
    # a descent in the sky above every roof: heights are free, only the limits count
    top = float(virtual_scenario.city.heights_m.max()) + 60.0
    route = np.array([[x0 + 10, y0 + 10, top + 40], [x0 + 40, y0 + 10, top + 40],
                      [x0 + 70, y0 + 10, top], [x0 + 100, y0 + 10, top]])
    before = polyline_time(route, limits.v_horizontal, limits.v_up, limits.v_down)
    polished = route.copy()
    lim = (limits.v_horizontal, limits.v_up, limits.v_down)
    while polish_altitudes(polished, refiner._cells, refiner._prisms, Speeds(*lim)):
        pass
    after = polyline_time(polished, *lim)
    assert after < before - 1.0
    assert after == pytest.approx(max(90.0 / lim[0], 40.0 / lim[2]), rel=1e-6)
    assert (polished[[0, -1]] == route[[0, -1]]).all()


def test_refiner_near_filter_changes_nothing(virtual_scenario, virtual_network):
    """Refining against the buildings near the route gives the whole city's answer."""
    from mctp.geometry.routes.routing import RouteRefiner

    data = lazy_flight_data_for(virtual_scenario, virtual_network)
    near = RouteRefiner.for_city(virtual_scenario.city, virtual_network.margin_m,
                                 virtual_scenario.network.corner_offset_m, data.limits)
    near.NEAR_FILTER_BUILDINGS = 0
    rng = np.random.default_rng(5)
    for k, j in rng.integers(0, data.n_terminals, (80, 2)):
        if k == j:
            continue
        start = data.refiner.relevel(data.routes.route_xyz(k, j))
        assert len(near._near(start)) < len(near.outline_edges)
        full_xyz, full_t = data.refiner.refine(start)
        near_xyz, near_t = near.refine(start)
        assert near_t == pytest.approx(full_t, abs=1e-9)
        assert np.allclose(near_xyz, full_xyz)
