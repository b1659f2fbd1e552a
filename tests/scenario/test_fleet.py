"""The optional ``[fleet]`` bounds: read, written, passed to the upper level, and more drones
than stations refused in one line (exit 2 from the command line)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.models.upper import AllocationProblem
from mctp.scenario.definition import Fleet, load_scenario, save_scenario
from tests.cli.test_cli import assert_one_line_error, run


def _with_fleet(scenario_file, folder, fleet_toml: str):
    """The scenario file with a ``[fleet]`` table added, its city beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "city.geojson").write_text((scenario_file.parent / "city.geojson").read_text())
    text = scenario_file.read_text()
    at = text.index("[[stations]]")
    (folder / "scenario.toml").write_text(text[:at] + "[fleet]\n" + fleet_toml + "\n\n" + text[at:])
    return folder / "scenario.toml"


def test_fleet_is_read_written_and_reaches_the_upper_level(virtual_scenario_file, tmp_path):
    """min_uavs / max_uavs round-trip through the file and bound the AllocationProblem."""
    path = _with_fleet(virtual_scenario_file, tmp_path / "a", "min_uavs = 2\nmax_uavs = 4")
    scenario = load_scenario(path)
    assert scenario.fleet == Fleet(min_uavs=2, max_uavs=4)
    again = load_scenario(save_scenario(scenario, tmp_path / "b" / "scenario.toml"))
    assert again.fleet == scenario.fleet
    t = len(scenario.terminals)
    data = SimpleNamespace(distance_m=np.ones((t, t)), time_s=np.ones((t, t)))
    problem = AllocationProblem.from_flight_data(scenario, data)
    assert (problem.min_uavs, problem.max_uavs) == (2, 4)
    # without [fleet]: one drone per station at most, and the file stays as it was
    plain = load_scenario(virtual_scenario_file)
    assert plain.fleet == Fleet()
    assert AllocationProblem.from_flight_data(plain, data).max_uavs == len(plain.stations)
    assert "[fleet]" not in save_scenario(plain, tmp_path / "c" / "scenario.toml").read_text()


@pytest.mark.parametrize(("fleet", "fragments"), [
    ("max_uavs = 12", ["scenario.toml: fleet: max_uavs = 12 is more than the 10 stations"]),
    ("min_uavs = 11", ["scenario.toml: fleet: min_uavs = 11 is more than the 10 stations"]),
    ("min_uavs = 3\nmax_uavs = 2", ["scenario.toml: fleet:", "max_uavs = 2 is below min_uavs = 3"]),
    ("min_uavs = 0", ["scenario.toml: fleet:", "min_uavs must be >= 1, got 0"]),
    ("max_uavs = 2.5", ["scenario.toml: fleet:", "max_uavs must be an integer"]),
    ("max_uav = 2", ["scenario.toml: fleet:", "unknown key 'max_uav'", "max_uavs"]),
])
def test_bad_fleet_exits_2(capsys, virtual_scenario_file, tmp_path, fleet, fragments):
    """More drones than stations (and other bad bounds) give one line naming the field."""
    path = _with_fleet(virtual_scenario_file, tmp_path / "bad", fleet)
    with pytest.raises(InputError):
        load_scenario(path)
    code, _, err = run(capsys, "solve", path, "--upper", "deap", "--lower", "none",
                       "-o", tmp_path / "plan.json")
    assert_one_line_error(code, err, *fragments)


def test_more_drones_than_stations_in_python(virtual_scenario):
    """The same one line from the Scenario and the AllocationProblem built in Python."""
    with pytest.raises(InputError, match=r"fleet: max_uavs = 4 is more than the 3 stations"):
        dataclasses.replace(virtual_scenario, stations=virtual_scenario.stations[:3],
                            fleet=Fleet(max_uavs=4))
    m, n = 3, 5
    with pytest.raises(InputError, match=r"^upper level: max_uavs = 4 is more than the 3 "
                                         r"stations \(one drone each\)$"):
        AllocationProblem(tuple(f"s{k}" for k in range(m)), tuple(f"i{k}" for k in range(n)),
                          np.ones((m + n, m + n)), np.ones((m + n, m + n)), np.ones(n),
                          max_uavs=4)
