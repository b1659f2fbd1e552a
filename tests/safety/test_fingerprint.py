"""Scenario fingerprints and plans bound to them."""

from __future__ import annotations

import dataclasses
import json
import warnings

import pytest

from mctp.errors import InputError, InputWarning
from mctp.plans.plan_binding import load_plan_for, mismatch
from mctp.plans.plan_file import read_plan_file as load_schedule
from mctp.scenario.definition import ConflictRules, load_scenario, save_scenario
from mctp.scenario.fingerprint import fingerprint_parts, scenario_fingerprint
from tests.safety.conftest import tiny_scenario


def test_same_content_same_fingerprint(tmp_path):
    """In memory, saved and read back, renamed, or with its city file re-indented: one
    fingerprint."""
    s = tiny_scenario()
    path = save_scenario(s, tmp_path / "a" / "scenario.toml")
    loaded = load_scenario(path)
    assert scenario_fingerprint(loaded) == scenario_fingerprint(s)
    assert scenario_fingerprint(dataclasses.replace(s, name="renamed")) == \
        scenario_fingerprint(s)
    city = tmp_path / "a" / "city.geojson"
    city.write_text(json.dumps(json.loads(city.read_text()), indent=3))
    assert scenario_fingerprint(load_scenario(path)) == scenario_fingerprint(s)


def test_preset_fingerprint_survives_saving(virtual_scenario, virtual_scenario_file):
    """paper-virtual in memory and as written to disk agree (footprints snapped to 1 mm)."""
    assert scenario_fingerprint(load_scenario(virtual_scenario_file)) == \
        scenario_fingerprint(virtual_scenario)


@pytest.mark.parametrize(("change", "part"), [
    (lambda s: dataclasses.replace(s, stations=(dataclasses.replace(
        s.stations[0], xyz=(331.0, 330.0, 46.0)), *s.stations[1:])), "stations"),
    (lambda s: dataclasses.replace(s, tasks=(dataclasses.replace(
        s.tasks[0], work_s=21.0), *s.tasks[1:])), "tasks"),
    (lambda s: dataclasses.replace(s, conflicts=ConflictRules(separation_m=25.0)), "settings"),
    (lambda s: tiny_scenario(heights_scale=1.01), "city"),
])
def test_any_edit_changes_its_part(change, part):
    """A moved station, a changed work time, a setting or a building height each change the
    fingerprint, and the part that changed is the one named."""
    s = tiny_scenario()
    edited = change(s)
    assert scenario_fingerprint(edited) != scenario_fingerprint(s)
    a, b = fingerprint_parts(s), fingerprint_parts(edited)
    assert part in {k for k in a if a[k] != b[k]}


def test_same_city_elsewhere_on_the_globe_is_another_city():
    """The same local metres placed at another origin (or ground height) change the city
    part; a city without a georeference keeps its fingerprint."""
    from mctp.geometry.city.georeference import Georef

    s = tiny_scenario()
    helsinki = dataclasses.replace(s, city=dataclasses.replace(
        s.city, georef=Georef.at(24.94, 60.17)))
    elsewhere = dataclasses.replace(s, city=dataclasses.replace(
        s.city, georef=Georef.at(24.95, 60.17)))
    higher = dataclasses.replace(s, city=dataclasses.replace(
        s.city, georef=Georef.at(24.94, 60.17, ground_m=30.0)))
    parts = [fingerprint_parts(x)["city"] for x in (s, helsinki, elsewhere, higher)]
    assert len(set(parts)) == 4
    assert fingerprint_parts(helsinki)["city"] == fingerprint_parts(dataclasses.replace(
        s, city=dataclasses.replace(s.city, georef=Georef.at(24.94, 60.17))))["city"]


def test_objective_weights_do_not_count():
    """Plans of the paper's Case 1 and Case 2 (q1 = 0.05 / 0.5) bind to the same scenario."""
    s = tiny_scenario()
    case2 = dataclasses.replace(s, objective=dataclasses.replace(s.objective, q1=0.5))
    assert scenario_fingerprint(case2) == scenario_fingerprint(s)


def test_defaults_do_not_count():
    """A setting left at its default is the same as not writing it (a setting added later
    at its default keeps older plans' fingerprints)."""
    s = tiny_scenario()
    assert scenario_fingerprint(dataclasses.replace(s, conflicts=ConflictRules())) == \
        scenario_fingerprint(s)


def test_plan_records_its_scenario(tiny):
    """A solved plan records the scenario's name and fingerprint, and they read back."""
    scenario, folder = tiny
    doc = json.loads((folder / "plan.json").read_text())
    assert doc["scenario"] == "tiny"
    assert doc["scenario_fingerprint"] == scenario_fingerprint(scenario)
    assert set(doc["scenario_parts"]) == {"city", "stations", "tasks", "settings"}
    plan = load_schedule(folder / "plan.json")
    assert plan.scenario_fingerprint == doc["scenario_fingerprint"]
    assert mismatch(scenario, plan, "plan.json") is None


def test_older_plan_without_fingerprint(tiny, tmp_path):
    """A plan without a fingerprint: the same scenario name warns; another name is refused
    naming both."""
    scenario, folder = tiny
    doc = json.loads((folder / "plan.json").read_text())
    del doc["scenario_fingerprint"], doc["scenario_parts"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(doc))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_plan_for(scenario, path)
    assert [w.category for w in caught] == [InputWarning]
    doc["scenario"] = "elsewhere"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="made for scenario 'elsewhere', not for "
                                         "scenario.toml's scenario 'tiny'"):
        load_plan_for(scenario, path)


@pytest.mark.parametrize("bad", [5, ["x"], {"city": 3}])
def test_bad_fingerprint_fields(tiny, tmp_path, bad):
    """A fingerprint that is not a string (or parts not strings) is a one-line error."""
    _, folder = tiny
    doc = json.loads((folder / "plan.json").read_text())
    key = "scenario_parts" if isinstance(bad, dict) else "scenario_fingerprint"
    doc[key] = bad
    (tmp_path / "p.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=f"p.json: {key} must be"):
        load_schedule(tmp_path / "p.json")
