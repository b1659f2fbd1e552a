"""Fuzzing the validator: corrupted plans are refused by the reader or reported, never a crash.

A valid plan's JSON is corrupted at random (numbers replaced by NaN, infinities, negative,
huge or non-numbers; lists truncated; keys dropped; nodes renamed; trajectories and visits
reordered or swapped between drones), written to a file and read back with
:func:`mctp.plans.schedule.load_schedule`. The reader may only raise
:class:`mctp.errors.InputError` (one line); whatever it accepts,
:func:`mctp.plans.validate.validate`
must turn into a report.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from mctp.errors import InputError
from mctp.pipeline.bilevel import solve
from mctp.plans.plan_file import read_plan_file as load_schedule
from mctp.plans.validate import ValidationReport, validate

#: What a number may be replaced with.
BAD_NUMBERS = [math.nan, math.inf, -math.inf, -1.0, -1e9, 0.0, 1e12, 1e308, -1e308, 10**400,
               "12", None, True, [1.0], {"a": 1}]


@pytest.fixture(scope="module")
def base(virtual_scenario):
    """A small scenario (6 tasks, 3 stations) and the JSON of a valid several-drone plan."""
    from mctp.pipeline.geometry import flight_data_for, network_for

    scenario = dataclasses.replace(virtual_scenario, name="fuzz",
                                   tasks=virtual_scenario.tasks[:6],
                                   stations=virtual_scenario.stations[:3],
                                   objective=dataclasses.replace(virtual_scenario.objective,
                                                                 q1=0.0))
    data = flight_data_for(scenario, network_for(scenario))
    schedule = solve(scenario, "deap", seed=1, params={"population": 20, "generations": 10},
                     flight_data=data)
    assert len(schedule.uavs) >= 2
    report = validate(scenario, schedule)
    assert report.valid, [v.message for v in report.violations]
    return scenario, json.loads(json.dumps(schedule.to_json()))


def _paths(node, prefix=()):
    """Every (path, value) in a JSON document, containers included."""
    yield prefix, node
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            yield from _paths(value, (*prefix, k))


def _get(doc, path):
    for key in path:
        doc = doc[key]
    return doc


def _set(doc, path, value):
    _get(doc, path[:-1])[path[-1]] = value


def _corrupt(doc, draw, node_ids) -> str:
    """Apply one random corruption to ``doc`` in place; return what was done."""
    op = draw(st.sampled_from(["number", "number", "truncate", "drop", "rename", "reorder",
                               "swap", "kind", "short-trajectory"]))
    uavs = doc.get("uavs") if isinstance(doc.get("uavs"), list) else []
    uavs = [u for u in uavs if isinstance(u, dict)]
    paths = list(_paths(doc))
    if op == "number":
        # pick the section first, so that the long trajectories do not drown the rest
        section = draw(st.sampled_from(["visits", "trajectory", "objective", "any"]))
        numbers = [p for p, v in paths if isinstance(v, int | float) and not isinstance(v, bool)
                   and (section == "any" or section in p)]
        if not numbers:
            return "number: none"
        path = numbers[draw(st.integers(0, len(numbers) - 1))]
        value = copy.deepcopy(draw(st.sampled_from(BAD_NUMBERS)))  # later ops may edit it
        _set(doc, path, value)
        return f"number {path} = {value!r}"
    if op == "truncate":
        lists = [p for p, v in paths if isinstance(v, list) and v]
        if not lists:
            return "truncate: none"
        path = lists[draw(st.integers(0, len(lists) - 1))]
        keep = draw(st.integers(0, len(_get(doc, path)) - 1))
        del _get(doc, path)[keep:]
        return f"truncate {path} to {keep}"
    if op == "drop":
        dicts = [p for p, v in paths if isinstance(v, dict) and v]
        if not dicts:
            return "drop: none"
        path = dicts[draw(st.integers(0, len(dicts) - 1))]
        target = _get(doc, path)
        key = draw(st.sampled_from(sorted(target)))
        del target[key]
        return f"drop {path}.{key}"
    visits = [(u, v) for u in uavs if isinstance(u.get("visits"), list)
              for v in u["visits"] if isinstance(v, dict)]
    if op == "rename":
        if not visits:
            return "rename: none"
        _, visit = visits[draw(st.integers(0, len(visits) - 1))]
        visit["node"] = draw(st.sampled_from([*node_ids, "zz", "", 5, None]))
        return f"rename to {visit['node']!r}"
    if op == "kind":
        if not visits:
            return "kind: none"
        _, visit = visits[draw(st.integers(0, len(visits) - 1))]
        visit["kind"] = draw(st.sampled_from(["station", "task", "hover", 1]))
        return f"kind {visit['kind']!r}"
    if not uavs:
        return f"{op}: none"
    u = uavs[draw(st.integers(0, len(uavs) - 1))]
    traj = u.get("trajectory") if isinstance(u.get("trajectory"), dict) else {}
    if op == "reorder":
        what = draw(st.sampled_from(["t_s", "xyz_m", "both", "visits"]))
        for key in (["t_s", "xyz_m"] if what == "both" else [what]):
            holder = u if key == "visits" else traj
            if isinstance(holder.get(key), list):
                holder[key] = holder[key][::-1]
        return f"reverse {what}"
    if op == "swap":
        other = uavs[draw(st.integers(0, len(uavs) - 1))]
        key = draw(st.sampled_from(["trajectory", "visits", "id"]))
        if key in u and key in other:
            u[key], other[key] = other[key], u[key]
        return f"swap {key}"
    # short-trajectory: both lists cut to the same length, so that the reader accepts it
    keep = draw(st.integers(1, 3))
    for key in ("t_s", "xyz_m"):
        if isinstance(traj.get(key), list):
            del traj[key][keep:]
    return f"short trajectory {keep}"


@settings(max_examples=150, deadline=None, phases=(Phase.explicit, Phase.reuse, Phase.generate),
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
def _read_or_refused(doc: dict, folder, done):
    """``doc`` written to ``folder`` and read back: the plan, or ``None`` when the reader
    refused it, which it must do in one line."""
    path = folder / "plan.json"
    path.write_text(json.dumps(doc))
    try:
        return load_schedule(path)
    except InputError as exc:
        assert "\n" not in str(exc), done
        return None


@given(data=st.data())
def test_corrupted_plan_is_refused_or_reported(data, base, tmp_path_factory):
    """The reader raises only a one-line InputError; the validator always returns a report."""
    scenario, doc = base
    doc = copy.deepcopy(doc)
    node_ids = [t.id for t in scenario.terminals]
    done = [_corrupt(doc, data.draw, node_ids) for _ in range(data.draw(st.integers(1, 3)))]
    schedule = _read_or_refused(doc, tmp_path_factory.mktemp("fuzz"), done)
    if schedule is None:
        return
    report = validate(scenario, schedule)
    assert isinstance(report, ValidationReport), done
    json.dumps(report.to_json())


def test_validator_reports_what_the_fuzzer_found(base, tmp_path):
    """Corruptions the reader lets through are named by the validator."""
    scenario, doc = base
    bad = copy.deepcopy(doc)
    middle = bad["uavs"][0]["visits"][1]
    middle["node"], middle["kind"] = "nowhere", "station"
    bad["objective"]["f2_distance_m"] = math.nan
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(bad))
    rules = {(v.rule, v.node) for v in validate(scenario, load_schedule(path)).violations}
    assert ("stations", "nowhere") in rules
    assert any(rule == "objective" for rule, _ in rules)


#: Unit mistakes: a number multiplied or divided by 3.6 (km/h), 100 (cm) or 1,000 (mm, ms).
UNIT_FACTORS = (3.6, 1 / 3.6, 100.0, 1 / 100, 1000.0, 1 / 1000)


def _unit_mistake(doc, draw) -> str:
    """Scale one non-zero number of the visits or trajectories, or move trajectory points
    into longitude/latitude degrees; return what was done."""
    op = draw(st.sampled_from(["visit", "trajectory-t", "trajectory-xyz", "degrees"]))
    uav = doc["uavs"][draw(st.integers(0, len(doc["uavs"]) - 1))]
    if op == "visit":
        visit = uav["visits"][draw(st.integers(0, len(uav["visits"]) - 1))]
        keys = [k for k in ("arrive_s", "work_s", "hold_s", "depart_s")
                if isinstance(visit.get(k), float | int) and visit[k] != 0]
        if not keys:
            return "visit: none"
        key, factor = draw(st.sampled_from(keys)), draw(st.sampled_from(UNIT_FACTORS))
        visit[key] *= factor
        return f"{visit['node']}.{key} x {factor:g}"
    traj = uav["trajectory"]
    xyz = traj["xyz_m"]
    # samples where the drone moves (retiming a sample inside a hover changes nothing)
    moving = [k for k in range(1, len(xyz)) if xyz[k] != xyz[k - 1]
              or (k + 1 < len(xyz) and xyz[k] != xyz[k + 1])]
    k = moving[draw(st.integers(0, len(moving) - 1))]
    factor = draw(st.sampled_from(UNIT_FACTORS))
    if op == "trajectory-t":
        # a time put after the next sample's (the order broken): a sample moved earlier at
        # low speed breaks only the thrust limit, which the validator does not check (it
        # checks speeds), and the last one moved later only slows the final centimetres
        factor = max(factor, 1 / factor)
        t = traj["t_s"]
        late = [j for j in moving if j + 1 < len(t) and t[j] * factor > t[j + 1]]
        if not late:
            return "trajectory-t: none"
        k = late[draw(st.integers(0, len(late) - 1))]
        t[k] *= factor
        return f"t_s[{k}] x {factor:g}"
    if op == "trajectory-xyz":
        axis = draw(st.integers(0, 2))
        traj["xyz_m"][k][axis] *= factor
        return f"xyz_m[{k}][{axis}] x {factor:g}"
    lo = draw(st.integers(0, len(traj["t_s"]) - 1))
    for j in range(lo, min(lo + draw(st.integers(1, 5)), len(traj["t_s"]))):
        traj["xyz_m"][j][:2] = [24.9386 + 0.0001 * j, 60.1678]
    return f"degrees from {lo}"


@settings(max_examples=80, deadline=None, phases=(Phase.explicit, Phase.reuse, Phase.generate),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_unit_mistakes_in_plans_are_reported(data, base, tmp_path_factory):
    """A plan with a time or coordinate in the wrong unit, or in degrees, is never valid."""
    scenario, doc = base
    doc = copy.deepcopy(doc)
    done = _unit_mistake(doc, data.draw)
    if done.endswith("none"):
        return
    schedule = _read_or_refused(doc, tmp_path_factory.mktemp("units"), done)
    if schedule is None:
        return
    report = validate(scenario, schedule)
    assert not report.valid, done
