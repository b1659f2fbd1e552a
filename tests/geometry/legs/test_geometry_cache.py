"""The geometry cache: hits give the same flight data, changed inputs never hit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.geometry.legs.geometry_cache import geometry_key
from mctp.pipeline.geometry import cached_flight_data_for
from mctp.scenario.presets import paper_virtual


@pytest.fixture(scope="module")
def small():
    """A small paper-virtual scenario (20 tasks, 2 stations)."""
    return paper_virtual(seed=3, n_tasks=20, n_stations=2)


def test_second_call_hits_and_agrees(small, tmp_path, monkeypatch):
    """The second call reads the cache: same matrices, same legs, built on demand too."""
    monkeypatch.setenv("MCTP_CACHE_DIR", str(tmp_path))
    first, info1 = cached_flight_data_for(small, nearest=2)
    second, info2 = cached_flight_data_for(small, nearest=2)
    assert (info1["cache"], info2["cache"]) == ("miss", "hit")
    assert np.array_equal(first.time_s, second.time_s)
    assert np.array_equal(first.distance_m, second.distance_m)
    assert np.array_equal(first.estimated, second.estimated)
    assert second.built_pairs() == first.built_pairs()
    for k, j in first.built_pairs()[::7]:
        assert np.array_equal(first.leg(k, j).xyz_m, second.leg(k, j).xyz_m)
    # an estimated leg is built on demand from the cached network, as it would be fresh
    k, j = map(int, np.argwhere(first.estimated)[0])
    assert np.array_equal(second.leg(k, j).t_s, first.leg(k, j).t_s)
    off, info3 = cached_flight_data_for(small, nearest=2, use_cache=False)
    assert info3["cache"] == "off" and np.array_equal(off.time_s, first.time_s)
    monkeypatch.setenv("MCTP_NO_CACHE", "1")
    assert cached_flight_data_for(small, nearest=2)[1]["cache"] == "off"


def test_changed_inputs_change_the_key(small, tmp_path, monkeypatch):
    """Moving a task, a network or drone setting, or the sparse setting misses the cache."""
    monkeypatch.setenv("MCTP_CACHE_DIR", str(tmp_path))
    base = geometry_key(small.site)
    task = small.tasks[0]
    moved = dataclasses.replace(small, tasks=(dataclasses.replace(
        task, xyz=(task.xyz[0] + 1.0, *task.xyz[1:])), *small.tasks[1:]))
    network = dataclasses.replace(small, network=dataclasses.replace(
        small.network, neighbours=small.network.neighbours + 1))
    uav = dataclasses.replace(small, uav=dataclasses.replace(small.uav, v_up=small.uav.v_up
                                                             + 0.5))
    city = dataclasses.replace(small, city=dataclasses.replace(
        small.city, heights_m=small.city.heights_m + 1.0))
    keys = {base, geometry_key(moved.site), geometry_key(network.site), geometry_key(uav.site),
            geometry_key(city.site), geometry_key(small.site, nearest=5)}
    assert len(keys) == 6
    assert geometry_key(small.site) == base
    cached_flight_data_for(small, nearest=2)
    data, info = cached_flight_data_for(moved, nearest=2)
    assert info["cache"] == "miss"
    assert np.allclose(data.routes.network.nodes_xyz[len(small.stations)], moved.tasks[0].xyz)
