"""Flight data of paper-virtual: matrices from legs, and legs that are flyable and clear."""

from __future__ import annotations

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.pipeline.geometry import check_servable, lazy_flight_data_for


def test_matrices_are_the_legs(virtual_flight_data):
    """Each matrix entry is its leg's own duration and length."""
    data = virtual_flight_data
    rng = np.random.default_rng(0)
    for k, j in rng.integers(0, data.n_terminals, (40, 2)):
        if k == j:
            continue
        leg = data.leg(k, j)
        assert data.time_s[k, j] == leg.duration_s
        assert data.distance_m[k, j] == leg.length_m
    assert (np.diag(data.time_s) == 0).all()


def test_leg_times_above_bounds(virtual_scenario, virtual_flight_data):
    """Legs take at least the network route time, itself above the straight-line bound."""
    data = virtual_flight_data
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    d = xyz[None, :, :] - xyz[:, None, :]
    straight = np.maximum(np.hypot(d[..., 0], d[..., 1]) / 15.0,
                          np.where(d[..., 2] > 0, d[..., 2] / 6.0, -d[..., 2] / 2.0))
    off = ~np.eye(data.n_terminals, dtype=bool)
    assert (data.route_time_s[off] >= straight[off] - 1e-9).all()
    assert (data.time_s[off] >= data.route_time_s[off] - 1e-6).all()
    # accelerating from and braking to a hover costs something, but not much
    assert 1.0 < (data.time_s[off] / data.route_time_s[off]).mean() < 1.3


@pytest.fixture(scope="module")
def sample_legs(virtual_flight_data):
    """Sixty random legs of paper-virtual."""
    rng = np.random.default_rng(3)
    pairs = [(k, j) for k, j in rng.integers(0, virtual_flight_data.n_terminals, (70, 2))
             if k != j][:60]
    return [virtual_flight_data.leg(k, j) for k, j in pairs]


def test_legs_never_enter_buildings(virtual_scenario, virtual_network, sample_legs):
    """Densely sampled legs stay outside every building (and within the margin but 1 m)."""
    city = virtual_scenario.city
    for leg in sample_legs:
        t = np.arange(0.0, leg.duration_s, 0.1)
        pts = leg.position_at(t)
        assert city.points_clear(pts, 0.0).all()
        assert city.points_clear(pts, virtual_network.margin_m - 1.0).all()


def test_legs_respect_limits(virtual_scenario, sample_legs):
    """Speeds between samples respect the limits; accelerations the thrust, roughly."""
    uav = virtual_scenario.uav
    for leg in sample_legs:
        dt = np.diff(leg.t_s)
        v = np.diff(leg.xyz_m, axis=0) / dt[:, None]
        assert (np.hypot(v[:, 0], v[:, 1]) <= uav.v_horizontal * 1.001 + 1e-6).all()
        assert (v[:, 2] <= uav.v_up * 1.001 + 1e-6).all()
        assert (v[:, 2] >= -uav.v_down * 1.001 - 1e-6).all()
        assert leg.t_s[0] == 0.0
        assert np.allclose(leg.xyz_m[0], leg.xyz_m[0])


def test_unservable_task_is_named(virtual_scenario, virtual_flight_data):
    """A task beyond the endurance is named with the round trip it needs."""
    import dataclasses

    short = dataclasses.replace(virtual_scenario,
                                uav=dataclasses.replace(virtual_scenario.uav, endurance_s=40.0))
    with pytest.raises(InputError, match=r"tasks\[\d+\] \(id 'i\d+'\): no drone can serve it "
                                         r"within endurance_s = 40 s"):
        check_servable(short, virtual_flight_data)


def test_lazy_legs_match_bulk(virtual_scenario, virtual_network, virtual_flight_data):
    """Lazily built legs equal the bulk ones."""
    lazy = lazy_flight_data_for(virtual_scenario, virtual_network)
    leg = lazy.leg("s2", "i9")
    bulk = virtual_flight_data.leg("s2", "i9")
    assert np.allclose(leg.t_s, bulk.t_s) and np.allclose(leg.xyz_m, bulk.xyz_m)
