"""The plausibility rules one by one, on small scenarios built in memory.

Each rule is checked on both sides of its threshold; the straight-line bound behind the
endurance check is checked against the real flight times (it must never exceed them, or
the check would refuse a servable task).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from shapely.geometry import box

from mctp.errors import InputError, InputWarning
from mctp.geometry.city.buildings import City
from mctp.scenario.definition import Scenario, Station, Task, UavModel
from mctp.scenario.plausibility import (
    check_degrees,
    check_endurance,
    check_heights,
    check_plausibility,
    check_stations,
    check_uav,
    enforce,
    straight_time_s,
)
from tests.safety.conftest import tiny_scenario


def levels(findings) -> list[str]:
    """The levels of the findings, in order."""
    return [f.level for f in findings]


def with_tasks(scenario, *xyz):
    """``scenario`` with its first tasks moved to ``xyz``."""
    tasks = list(scenario.tasks)
    for k, p in enumerate(xyz):
        tasks[k] = dataclasses.replace(tasks[k], xyz=p)
    return dataclasses.replace(scenario, tasks=tuple(tasks))


def test_presets_and_tiny_are_plausible(virtual_scenario):
    """The built-in paper-virtual scenario and the tiny one raise nothing."""
    assert check_plausibility(virtual_scenario) == []
    assert check_plausibility(tiny_scenario()) == []


@pytest.mark.parametrize(("xyz", "expected"), [
    ((24.9386, 60.1678, 30.0), ["warning"]),        # degrees to 4 decimals, one of six
    ((24.93, 60.16, 30.0), []),                      # 2 decimals: metres as written
    ((124.9386, 60.1678, 30.0), ["warning"]),        # still in the degree box
    ((190.1234, 60.1678, 30.0), []),                 # x beyond 180: not a longitude
    ((500.1234, 500.5678, 30.0), []),                # metres with decimals, elsewhere
])
def test_one_point_in_degrees(xyz, expected):
    """One task in the degree box among metre coordinates: a warning when it looks like
    degrees (4 decimals), nothing otherwise."""
    findings = check_degrees(with_tasks(tiny_scenario(), xyz))
    assert levels(findings) == expected
    if expected:
        assert "tasks[0] (id 'i1')" in findings[0].message


def test_all_points_in_degrees_is_an_error():
    """Every station and task in the degree box of a km-sized city: an error, whatever the
    decimals."""
    s = tiny_scenario()
    s = dataclasses.replace(
        s, stations=tuple(dataclasses.replace(st, xyz=(24.9386 + k, 60.1678, 40.0))
                          for k, st in enumerate(s.stations)),
        tasks=tuple(dataclasses.replace(t, xyz=(25.0123 + k, 60.2345 + k, 30.0))
                    for k, t in enumerate(s.tasks)))
    assert levels(check_degrees(s)) == ["error"]


def test_metres_in_the_corner_are_not_degrees():
    """Every terminal in the corner box but written as round metres (a small hand-made
    scenario at the origin): nothing."""
    s = tiny_scenario()
    s = dataclasses.replace(
        s, stations=tuple(dataclasses.replace(st, xyz=(1.0 + k, 1.0, 40.0))
                          for k, st in enumerate(s.stations)),
        tasks=tuple(dataclasses.replace(t, xyz=(1.0, 60.0 + k, 30.0))
                    for k, t in enumerate(s.tasks)))
    assert check_degrees(s) == []


def test_tasks_in_degrees_beside_metre_stations():
    """All tasks in degrees, the stations in metres: a warning for every task."""
    s = tiny_scenario()
    s = dataclasses.replace(s, tasks=tuple(
        dataclasses.replace(t, xyz=(24.9386 + 0.0101 * k, 60.1678, 30.0))
        for k, t in enumerate(s.tasks)))
    findings = check_degrees(s)
    assert levels(findings) == ["warning"] * len(s.tasks)
    assert "4 of 6 stations and tasks" in findings[0].message


def test_degree_rule_off_in_a_small_city():
    """In a 300 m city the degree box is a quarter of it: no degree finding at all."""
    city = City.from_footprints([box(100, 100, 150, 150)], [20.0], ["b1"], (0, 0, 300, 300))
    s = Scenario("small", city, (Station("s1", (125.0, 125.0, 26.0)),),
                 (Task("i1", (24.9386, 60.1678, 30.0)), Task("i2", (50.1234, 80.5678, 30.0))))
    assert check_degrees(s) == []


@pytest.mark.parametrize(("xyz", "expected"), [
    ((330.0, 330.0, 46.0), []),            # 6 m above the roof of b1 (40 m)
    ((330.0, 330.0, 75.0), ["warning"]),   # 35 m above that roof
    ((500.0, 200.0, 5.0), []),             # a ground pad in the open
    ((500.0, 200.0, 150.0), ["warning"]),  # hovering above a street
    ((362.0, 330.0, 60.0), []),            # over the roof's margin ring, 20 m up
])
def test_station_above_roof_or_ground(xyz, expected):
    """A station is plausible within 30 m above a roof or the open ground."""
    s = tiny_scenario()
    s = dataclasses.replace(s, stations=(dataclasses.replace(s.stations[0], xyz=xyz),
                                         *s.stations[1:]))
    findings = check_stations(s)
    assert levels(findings) == expected
    if expected:
        assert "stations[0] (id 's1')" in findings[0].message


@pytest.mark.parametrize(("changes", "expected", "fragment"), [
    ({}, [], None),
    ({"v_horizontal": 54.0}, ["error"], "54 km/h is 15 m/s"),
    ({"v_horizontal": 15.0 * 100}, ["error"], "v_horizontal = 1500"),
    ({"v_horizontal": 35.0}, ["warning"], "above consumer"),
    ({"v_horizontal": 15.0 / 100}, ["warning"], "unusually slow"),
    ({"v_up": 6.0 * 3.6}, ["warning"], "v_up = 21.6"),
    ({"v_up": 40.0}, ["error"], "v_up = 40"),
    ({"v_down": 20.0}, ["error"], "v_down = 20"),
    ({"thrust_max_n": 200.0}, ["warning"], "20 times the weight"),
    ({"thrust_max_n": 16.0 * 100}, ["error"], "163 times the weight"),
    ({"mass_kg": 40.0, "thrust_max_n": 800.0, "thrust_min_n": 300.0}, ["warning"], "mass_kg"),
    ({"mass_kg": 1000.0 * 2, "thrust_max_n": 40000.0, "thrust_min_n": 1.0}, ["error"],
     "heavier than any multirotor"),
    ({"endurance_s": 1800.0 * 100}, ["warning"], "long for a battery"),
])
def test_drone_limits(changes, expected, fragment):
    """Speeds, thrust, mass and endurance against what a multirotor can do."""
    s = dataclasses.replace(tiny_scenario(), uav=dataclasses.replace(UavModel(), **changes))
    findings = check_uav(s)
    assert levels(findings) == expected, findings
    if fragment:
        assert fragment in findings[0].message and "tiny: uav" in findings[0].message


def test_drag_bound_admits_real_drones():
    """Real multirotors' specifications pass: Phantom 4 Pro (1.39 kg, 20 m/s), Inspire 2
    (3.44 kg, 26 m/s) with a thrust of about twice their weight."""
    for mass, speed in ((1.39, 20.0), (3.44, 26.0)):
        uav = UavModel(v_horizontal=speed, mass_kg=mass, thrust_max_n=2.0 * 9.81 * mass,
                       thrust_min_n=0.5 * 9.81 * mass)
        assert check_uav(dataclasses.replace(tiny_scenario(), uav=uav)) == []


@pytest.mark.parametrize(("zs", "expected"), [
    ((4000.0,), ["error"]),                       # the centimetre mistake
    ((250.0,), ["warning"]),                      # 180 m above the tallest roof
    ((350.0, 600.0), ["warning", "warning"]),     # 600 m reached through the task at 350 m
    ((600.0,), ["error"]),                        # alone, no link reaches it
])
def test_heights(zs, expected):
    """Terminals no link can reach are errors; far above the roofs, warnings."""
    s = with_tasks(tiny_scenario(), *[(500.0 + 100 * k, 500.0, z) for k, z in enumerate(zs)])
    assert levels(check_heights(s)) == expected


def test_straight_bound_never_exceeds_real_flight(tiny):
    """The bound used before the geometry is below every real leg time, so the endurance
    check refuses only what the geometry would refuse too."""
    from mctp.pipeline.geometry import flight_data_for

    scenario, _ = tiny
    data = flight_data_for(scenario)
    xyz = np.array([t.xyz for t in scenario.terminals])
    bound = straight_time_s(xyz[:, None, :], xyz[None, :, :], scenario.uav)
    off = ~np.eye(len(xyz), dtype=bool)
    assert (bound[off] <= data.time_s[off] + 1e-9).all()
    assert (bound[off] > 0.5 * data.time_s[off]).all()  # and not a trivial bound


def test_endurance_by_straight_lines():
    """The task with the longest straight round trip: an endurance one second short of it
    is an error naming that task; one second more, no error."""
    s = tiny_scenario()
    uav = s.uav
    st = np.array([x.xyz for x in s.stations])
    need = [straight_time_s(st, np.array(t.xyz), uav).min()
            + straight_time_s(np.array(t.xyz), st, uav).min() + t.work_s for t in s.tasks]
    k = int(np.argmax(need))
    for endurance, expected in ((need[k] - 1.0, ["error"]), (need[k] + 1.0, [])):
        case = dataclasses.replace(s, uav=dataclasses.replace(uav, endurance_s=endurance))
        findings = check_endurance(case)
        assert levels(findings) == expected
        if expected:
            assert (f"tasks[{k}] (id '{s.tasks[k].id}'): no drone can serve it"
                    in findings[0].message)


def test_enforce_raises_errors_and_warns():
    """enforce: the first error raises; warnings are InputWarnings, one per finding."""
    with pytest.raises(InputError, match="v_horizontal = 54"):
        enforce(dataclasses.replace(tiny_scenario(), uav=UavModel(v_horizontal=54.0)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        enforce(with_tasks(tiny_scenario(), (24.9386, 60.1678, 30.0)))
    assert [w.category for w in caught] == [InputWarning]
