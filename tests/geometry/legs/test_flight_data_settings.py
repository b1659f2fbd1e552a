"""The sparse sizes as settings: ``[flight_data]`` in the scenario, the CLI overrides, and
the geometry cache key."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mctp.geometry.legs.flight_data as flight_data
from mctp.errors import InputError
from mctp.geometry.legs.geometry_cache import geometry_key
from mctp.pipeline.geometry import cached_flight_data_for
from mctp.scenario.definition import (
    FlightDataSettings,
    load_scenario,
    save_scenario,
    scenario_to_dict,
    scenario_to_toml,
)
from mctp.scenario.presets import paper_virtual
from tests.cli_run import run


@pytest.fixture(scope="module")
def small():
    """A small paper-virtual scenario (20 tasks, 2 stations)."""
    return paper_virtual(seed=3, n_tasks=20, n_stations=2)


def test_settings_round_trip_and_defaults(small, tmp_path):
    """``[flight_data]`` is written only when set, and read back as written."""
    assert "[flight_data]" not in scenario_to_toml(small)
    custom = dataclasses.replace(small, flight_data=FlightDataSettings(nearest=7,
                                                                       station_nearest=2))
    path = save_scenario(custom, tmp_path / "s.toml")
    assert "[flight_data]\nnearest = 7\nstation_nearest = 2" in path.read_text()
    assert load_scenario(path).flight_data == FlightDataSettings(7, 2)


@pytest.mark.parametrize(("value", "expected"), [
    ("0", "nearest must be >= 1, got 0"),
    ("-3", "nearest must be >= 1, got -3"),
    ("2.5", "nearest must be an integer, got 2.5"),
    ('"ten"', "nearest must be an integer, got 'ten'"),
])
def test_bad_settings_are_one_line(small, tmp_path, value, expected):
    """A bad size names the file, the table and the key, on one line."""
    path = save_scenario(small, tmp_path / "s.toml")
    path.write_text(path.read_text() + f"\n[flight_data]\nstation_nearest = {value}\n")
    with pytest.raises(InputError) as err:
        load_scenario(path)
    message = str(err.value)
    assert message.startswith("s.toml: flight_data: station_") and expected in message
    assert "\n" not in message
    path.write_text(path.read_text().replace("station_nearest", "nearst"))
    with pytest.raises(InputError, match="unknown key 'nearst'; did you mean 'nearest'"):
        load_scenario(path)


@pytest.mark.parametrize("value", ["0", "-1", "2.5", "x"])
@pytest.mark.parametrize("command", ["solve", "flight-data"])
def test_bad_flags_exit_2(capsys, virtual_scenario_file, tmp_path, command, value):
    """``--nearest`` / ``--station-nearest`` refuse anything but an integer >= 1."""
    extra = ["-o", tmp_path / "p.json"] if command == "solve" else ["--json"]
    for flag in ("--nearest", "--station-nearest"):
        code, _, err = run(capsys, command, virtual_scenario_file, flag, value, *extra)
        assert code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err
        assert f"argument {flag}" in lines[0] and "integer >= 1" in lines[0]


def test_flags_override_the_scenario(small):
    """The flags replace the scenario's settings, each on its own."""
    from argparse import Namespace

    from mctp.cli.parser import with_sparse_sizes

    custom = dataclasses.replace(small, flight_data=FlightDataSettings(7, 2))
    assert with_sparse_sizes(custom, Namespace(nearest=None, station_nearest=None)) is custom
    both = with_sparse_sizes(custom, Namespace(nearest=4, station_nearest=None))
    assert both.flight_data == FlightDataSettings(4, 2)


def test_changed_sizes_never_reuse_stale_legs(small, tmp_path, monkeypatch):
    """The sizes are part of the geometry key: a changed one misses the cache and builds
    its own legs; the same one hits."""
    monkeypatch.setenv("MCTP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(flight_data, "SPARSE_ABOVE_TERMINALS", 10)  # 22 terminals: sparse
    a = dataclasses.replace(small, flight_data=FlightDataSettings(2, 1))
    b = dataclasses.replace(small, flight_data=FlightDataSettings(4, 1))
    c = dataclasses.replace(small, flight_data=FlightDataSettings(2, 2))
    assert len({geometry_key(x.site) for x in (a, b, c)}) == 3
    assert geometry_key(a.site) == geometry_key(small.site, nearest=2, station_nearest=1)
    data_a, info_a = cached_flight_data_for(a)
    data_b, info_b = cached_flight_data_for(b)
    data_c, info_c = cached_flight_data_for(c)
    assert (info_a["cache"], info_b["cache"], info_c["cache"]) == ("miss",) * 3
    assert (data_a.estimate["nearest"], data_b.estimate["nearest"]) == (2, 4)
    assert data_c.estimate["station_nearest"] == 2
    assert set(data_a.built_pairs()) < set(data_b.built_pairs())
    assert data_b.n_estimated < data_a.n_estimated
    again, info = cached_flight_data_for(a)
    assert info["cache"] == "hit" and np.array_equal(again.estimated, data_a.estimated)
    summary = flight_data.flight_summary(data_b)["sparse"]
    assert summary == {"nearest": 4, "station_nearest": 1, "legs_built": data_b.legs_built,
                       "estimated": data_b.n_estimated}
    # at or below the sparse threshold the sizes do not matter: one dense entry
    monkeypatch.setattr(flight_data, "SPARSE_ABOVE_TERMINALS", 100)
    assert geometry_key(a.site) == geometry_key(b.site) == geometry_key(small.site)


def test_unset_sizes_follow_the_number_of_tasks(small):
    """Unset ``[flight_data]`` sizes are 10 + 3 up to 200 tasks and 20 + 5 above; a set
    one wins on its own, the other still by size."""
    sized_sparse_sizes, sparse_sizes = flight_data.sized_sparse_sizes, flight_data.sparse_sizes

    assert sized_sparse_sizes(1) == sized_sparse_sizes(200) == (10, 3)
    assert sized_sparse_sizes(201) == sized_sparse_sizes(5000) == (20, 5)

    class Sized:  # sparse_sizes reads only these three of a site
        def __init__(self, n_tasks, settings):
            self.n_tasks = n_tasks
            self.terminal_ids = tuple(range(n_tasks + 20))
            self.flight_data = settings

    assert flight_data.SPARSE_ABOVE_TERMINALS < 200
    assert sparse_sizes(Sized(200, FlightDataSettings())) == (10, 3)
    assert sparse_sizes(Sized(1000, FlightDataSettings())) == (20, 5)
    assert sparse_sizes(Sized(200, FlightDataSettings(nearest=30))) == (30, 3)
    assert sparse_sizes(Sized(1000, FlightDataSettings(station_nearest=2))) == (20, 2)
    half = dataclasses.replace(small, flight_data=FlightDataSettings(station_nearest=3))
    assert scenario_to_dict(half)["flight_data"] == {"station_nearest": 3}
    assert "flight_data" not in scenario_to_dict(small)
