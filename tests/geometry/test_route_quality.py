"""Route quality of the default network against a 4x denser reference on paper-virtual."""

from __future__ import annotations

import dataclasses

import numpy as np

from mctp.geometry.flight_data import FlightData
from mctp.geometry.network import denser_settings, merge_networks, network_for


def test_routes_close_to_denser_reference(virtual_scenario, virtual_network):
    """Route times are near those on a 4x denser network and above the straight-line bound."""
    dense_scenario = dataclasses.replace(
        virtual_scenario, network=denser_settings(virtual_scenario.network))
    reference = merge_networks(virtual_network, network_for(dense_scenario))
    assert reference.n_nodes > 3 * virtual_network.n_nodes
    base = FlightData.lazy(virtual_scenario, virtual_network).route_time_s
    # the reference holds every base route; relevelling may still favour either one
    ref = np.minimum(FlightData.lazy(virtual_scenario, reference).route_time_s, base)
    off = ~np.eye(len(base), dtype=bool)
    ratio = base[off] / ref[off]
    assert ratio.mean() < 1.005
    assert np.percentile(ratio, 95) < 1.02
    assert (ratio <= 1.02).mean() > 0.97
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    d = xyz[None] - xyz[:, None]
    bound = np.maximum(np.hypot(d[..., 0], d[..., 1]) / 15.0,
                       np.where(d[..., 2] > 0, d[..., 2] / 6.0, -d[..., 2] / 2.0))
    assert (base[off] >= bound[off] - 1e-9).all()
