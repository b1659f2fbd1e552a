"""Scenario model and TOML io: round trips and one-line errors for bad files."""

from __future__ import annotations

import math

import pytest

from mctp.errors import InputError
from mctp.scenario.definition import (
    ConflictRules,
    Task,
    UavModel,
    load_scenario,
    save_scenario,
    scenario_to_dict,
)


def _rewrite(path, old, new):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


@pytest.fixture
def scenario_file(virtual_scenario, tmp_path):
    """A fresh copy of the paper-virtual scenario file to corrupt."""
    return save_scenario(virtual_scenario, tmp_path / "scenario.toml")


def test_round_trip(virtual_scenario, scenario_file):
    """Saving and loading gives back the same stations, tasks and settings."""
    loaded = load_scenario(scenario_file)
    assert scenario_to_dict(loaded) == scenario_to_dict(virtual_scenario)
    assert len(loaded.city) == len(virtual_scenario.city)


def test_defaults_are_phantom_2():
    """The drone defaults are the paper's Table 3 plus 30 min endurance."""
    uav = UavModel()
    assert (uav.v_horizontal, uav.v_up, uav.v_down) == (15.0, 6.0, 2.0)
    assert (uav.mass_kg, uav.thrust_min_n, uav.thrust_max_n) == (1.0, 9.0, 16.0)
    assert uav.endurance_s == 1800.0


def test_negative_work_time_names_task(scenario_file):
    """A negative work time names the file, the task index, its id and the field."""
    _rewrite(scenario_file, 'id = "i4"\nxyz', 'id = "i4"\nwork_s = -5\nxyz')
    text = scenario_file.read_text()
    # the task keeps its original work_s line too; drop it so the key is not repeated
    block = text[text.index('id = "i4"'):]
    block_fixed = block.replace("work_s = 30.0\n", "", 1)
    scenario_file.write_text(text.replace(block, block_fixed))
    with pytest.raises(InputError) as err:
        load_scenario(scenario_file)
    assert str(err.value) == "scenario.toml: tasks[3] (id 'i4'): work_s must be >= 0, got -5"


@pytest.mark.parametrize(("old", "new", "expected"), [
    ("v_horizontal = 15.0", "v_horizontal = nan", "uav: v_horizontal must be a finite number"),
    ("v_up = 6.0", "v_up = -6.0", "uav: v_up must be > 0, got -6"),
    ("separation_m = 20.0", 'separation_m = "20"', "conflicts: separation_m must be a number"),
    ('mode = "exact"', 'mode = "exakt"', "did you mean 'exact'?"),
    ("swap_s = 60.0", "swapp_s = 60.0", "uav: unknown key 'swapp_s'; did you mean 'swap_s'?"),
    ('id = "s1"\n', "", "stations[0]: missing required field 'id'"),
    ("[uav]", "[uav\n", "malformed TOML"),
    ('format = "mctp.scenario/1"', 'format = "mctp.scenario/9"', "format must be"),
])
def test_bad_values_one_line(scenario_file, old, new, expected):
    """Each bad value gives one line naming the file and field."""
    _rewrite(scenario_file, old, new)
    with pytest.raises(InputError) as err:
        load_scenario(scenario_file)
    message = str(err.value)
    assert expected in message
    assert message.startswith("scenario.toml")
    assert "\n" not in message


def test_task_inside_building(scenario_file, virtual_scenario):
    """A task placed inside a building is refused, naming the task and the building."""
    poly = virtual_scenario.city.footprints[0]
    c = poly.centroid
    old = "xyz = [" + ", ".join(repr(v) for v in virtual_scenario.tasks[0].xyz) + "]"
    _rewrite(scenario_file, old, f"xyz = [{c.x}, {c.y}, 20.0]")
    with pytest.raises(InputError, match=r"tasks\[0\] \(id 'i1'\): xyz .* is inside building 'b1'"):
        load_scenario(scenario_file)


def test_task_outside_bounds(scenario_file, virtual_scenario):
    """A task outside the city's bounds is refused."""
    old = "xyz = [" + ", ".join(repr(v) for v in virtual_scenario.tasks[0].xyz) + "]"
    _rewrite(scenario_file, old, "xyz = [5000.0, 10.0, 20.0]")
    with pytest.raises(InputError, match="outside the city's bounds"):
        load_scenario(scenario_file)


def test_missing_files(tmp_path, scenario_file):
    """A missing scenario or city file is named."""
    with pytest.raises(InputError, match="nope.toml: no such file"):
        load_scenario(tmp_path / "nope.toml")
    (scenario_file.parent / "city.geojson").unlink()
    with pytest.raises(InputError, match="city.geojson: no such file"):
        load_scenario(scenario_file)


def test_empty_city(scenario_file):
    """A city file without buildings is refused."""
    (scenario_file.parent / "city.geojson").write_text(
        '{"type": "FeatureCollection", "features": []}')
    with pytest.raises(InputError, match="city.geojson: the city has no buildings"):
        load_scenario(scenario_file)


def test_zero_tasks(scenario_file):
    """A scenario without tasks is refused."""
    text = scenario_file.read_text()
    scenario_file.write_text(text[: text.index("[[tasks]]")])
    with pytest.raises(InputError, match="tasks: at least one is needed"):
        load_scenario(scenario_file)


def test_types_validate_directly():
    """The frozen types validate on construction too."""
    with pytest.raises(InputError, match="work_s must be >= 0"):
        Task("t", (0.0, 0.0, 10.0), -1.0)
    with pytest.raises(InputError, match="xyz must be finite"):
        Task("t", (math.nan, 0.0, 10.0))
    with pytest.raises(InputError, match="shape must be one of"):
        ConflictRules(shape="cube")
