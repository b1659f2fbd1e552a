"""Bad input never crashes: fuzzed readers, missing backends, time limits, zero stations."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mctp.errors import InputError
from mctp.plans.plan_file import read_plan_file as load_schedule
from mctp.scenario.definition import load_scenario
from mctp.solvers.registry import Backend, get_upper


@pytest.fixture(scope="module")
def scenario_text(virtual_scenario_file):
    """The paper-virtual scenario file's text."""
    return virtual_scenario_file.read_text()


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_scenario_never_crashes(data, scenario_text, virtual_scenario_file,
                                       tmp_path_factory):
    """Random edits of a scenario file load or give an InputError, never another exception."""
    lines = scenario_text.splitlines()
    k = data.draw(st.integers(0, len(lines) - 1))
    junk = data.draw(st.sampled_from(["= 1", "nan", "-1", '"x"', "[", "]]", "inf", "0", "true",
                                      "[1, 2]", "{a = 1}", "é", ""]))
    mode = data.draw(st.sampled_from(["replace-value", "delete", "append", "unit", "degrees"]))
    number = lines[k].split("=")[-1].strip() if "=" in lines[k] else ""
    if mode == "unit" and number.replace(".", "", 1).isdigit():  # km/h, cm, mm mistakes
        factor = data.draw(st.sampled_from([3.6, 1 / 3.6, 100.0, 0.01, 1000.0, 0.001]))
        lines[k] = lines[k].split("=")[0] + f"= {float(number) * factor!r}"
    elif mode == "degrees" and lines[k].startswith("xyz = ["):
        z = lines[k].split(",")[2].strip(" ]")
        lines[k] = f"xyz = [{data.draw(st.floats(-180, 180)):.4f}, " \
                   f"{data.draw(st.floats(-90, 90)):.4f}, {z}]"
    elif mode == "delete":
        del lines[k]
    elif mode == "append":
        lines[k] = lines[k] + " " + junk
    elif "=" in lines[k]:
        lines[k] = lines[k].split("=")[0] + "= " + junk
    folder = tmp_path_factory.mktemp("fuzz")
    city = (virtual_scenario_file.parent / "city.geojson").read_text()
    (folder / "city.geojson").write_text(city)
    path = folder / "scenario.toml"
    path.write_text("\n".join(lines))
    try:
        scenario = load_scenario(path)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    from mctp.scenario.plausibility import check_plausibility  # loaded: nothing impossible in it

    assert not [f for f in check_plausibility(scenario) if f.level == "error"]


@settings(max_examples=60, deadline=None)
@given(doc=st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.text(max_size=5)
                        | st.integers(), lambda inner: st.lists(inner, max_size=3)
                        | st.dictionaries(st.sampled_from(["format", "uavs", "id", "visits",
                                                           "trajectory", "t_s", "xyz_m", "node",
                                                           "kind"]), inner, max_size=4),
                        max_leaves=12))
def test_fuzzed_plan_reader_never_crashes(doc, tmp_path_factory):
    """Random JSON documents read as a plan give an InputError, never another exception."""
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    if isinstance(doc, dict):
        doc.setdefault("format", "mctp.plan/1")
    path.write_text(json.dumps(doc))
    try:
        load_schedule(path)
    except InputError as exc:
        assert "\n" not in str(exc)


def test_zero_stations(scenario_text, virtual_scenario_file, tmp_path):
    """A scenario without stations is refused with one line."""
    text = scenario_text
    start, end = text.index("[[stations]]"), text.index("[[tasks]]")
    (tmp_path / "city.geojson").write_text((virtual_scenario_file.parent / "city.geojson")
                                           .read_text())
    (tmp_path / "scenario.toml").write_text(text[:start] + text[end:])
    with pytest.raises(InputError, match="stations: at least one is needed"):
        load_scenario(tmp_path / "scenario.toml")


def test_missing_backend_names_the_fix():
    """A backend whose library is missing says how to install it."""
    fake = Backend("ghost", "upper", "mctp.solvers.upper.deap_ga", "test",
                   ("no_such_library_xyz",), "pip install no-such-library")
    status = fake.available()
    assert not status and "pip install no-such-library" in status.reason
    with pytest.raises(InputError, match="upper solver 'ghost' is unavailable.*pip install"):
        fake.load()


def test_deap_honours_time_limit(virtual_scenario, virtual_flight_data):
    """The GA stops at its time limit with its best plan and status timeout."""
    from mctp.models.upper import AllocationProblem

    problem = AllocationProblem.from_flight_data(virtual_scenario, virtual_flight_data)
    solve = get_upper("deap").load()
    solve(problem, params={"generations": 1})  # compile first
    t0 = time.perf_counter()
    result = solve(problem, time_limit_s=1.0, params={"generations": 10**6})
    assert time.perf_counter() - t0 < 2.5
    assert result.status == "timeout" and result.evaluation.feasible
    assert np.isfinite(result.objective)
