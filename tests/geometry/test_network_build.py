"""The compiled network build gives the links of the numpy build it replaced, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from mctp.geometry.city_presets import virtual_city
from mctp.geometry.kinematics import KinematicLimits
from mctp.geometry.network import (
    _candidate_links,
    build_network,
    layer_index,
    layered_points,
    rooftop_exit_points,
)
from mctp.scenario import UavModel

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
    settings = dict(margin_m=5.0, corner_offset_m=2.0, layer_step_m=10.0, min_altitude_m=10.0,
                    edge_spacing_m=spacing)
    net = build_network(city, terminals, [f"t{k}" for k in range(len(terminals))], limits,
                        neighbours=neighbours, terminal_neighbours=60, radius_m=250.0,
                        **settings)
    points, _ = layered_points(city, 5.0, 2.0, 10.0, 10.0, spacing)
    exits = rooftop_exit_points(city, terminals, 7.0)
    nodes = np.concatenate([terminals, points, exits])
    layers = layer_index(nodes[:, 2], 10.0, 10.0)
    slope = min(limits.v_down, limits.v_up) / limits.v_horizontal
    old = candidate_links(nodes, layers, len(terminals), neighbours, 60, 250.0, slope)
    new = _candidate_links(nodes, layers, len(terminals), neighbours, 60, 250.0, slope)
    assert np.array_equal(old, new)
    indptr, indices, length, times = reference_links(city, nodes, old, 5.0, limits)
    assert np.array_equal(net.nodes_xyz, nodes)
    assert np.array_equal(net.indptr, indptr)
    assert np.array_equal(net.indices, indices)
    assert np.array_equal(net.length_m, length)
    assert np.array_equal(net.time_s, times)
