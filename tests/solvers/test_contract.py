"""The backend contract: one result type from every backend, typed configs, and a backend
added by one module and one registry entry (a dummy one, registered here only)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.models.lower import HoldingProblem, check_holds
from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute, evaluate
from mctp.solvers import registry
from mctp.solvers.registry import Backend
from mctp.solvers.results import SOLUTIONS, STATUSES, TERMINATIONS, Result, upper_result
from tests.cli_run import run
from tests.solvers.test_time_limits import _random_problem

# ------------------------------------------------------------------ the dummy backend


@dataclass(frozen=True)
class DummyConfig:
    """The dummy's one parameter: ``fail``, to find nothing."""

    fail: bool = False


def dummy_solve(problem: AllocationProblem, config: DummyConfig, *, seed: int, stop,
                progress: bool = False) -> Result:
    """Every task on the first station's drone, in index order, back to its station
    (swapping the battery there whenever the next task would not fit the sortie)."""
    if config.fail:
        return upper_result("dummy", None, None, "error", 0.0, message="asked to fail")
    m, t = problem.n_stations, problem.time_s
    stops, here, used = [], 0, 0.0
    for j in range(m, m + problem.n_tasks):
        work = float(problem.work_s[j - m])
        if here != 0 and used + t[here, j] + work + t[j, 0] > problem.endurance_s:
            stops.append(0)
            here, used = 0, 0.0
        stops.append(j)
        used += t[here, j] + work
        here = j
    plan = AllocationPlan((UavRoute(0, tuple(stops), 0),))
    return upper_result("dummy", plan, evaluate(problem, plan), "converged", 0.0, 1)


DUMMY = Backend("dummy", "upper", __name__, "every task on one drone (a test backend)",
                function="dummy_solve", config="DummyConfig", default_time_limit_s=None)
#: A lower backend that is only a registry entry: priority planning under another name.
DUMMY_LOWER = Backend("dummy-lower", "lower", "mctp.solvers.lower.greedy",
                      "priority planning again (a test backend)", function="solve_one",
                      config="GreedyConfig", exact=False)


@pytest.fixture
def with_dummy(monkeypatch):
    """The registry with the two dummies added (nothing else changed)."""
    monkeypatch.setitem(registry.UPPER_BACKENDS, "dummy", DUMMY)
    monkeypatch.setitem(registry.LOWER_BACKENDS, "dummy-lower", DUMMY_LOWER)


def test_dummy_is_listed_and_accepted_by_solve(with_dummy, capsys, virtual_scenario_file,
                                               tmp_path):
    """``mctp solvers`` lists the dummies; ``mctp solve --upper dummy --lower dummy-lower``
    writes a plan that ``mctp validate`` accepts but for conflicts and stations."""
    code, out, _ = run(capsys, "solvers", "--json")
    names = {(row["level"], row["name"]) for row in json.loads(out)}
    assert code == 0 and {("upper", "dummy"), ("lower", "dummy-lower")} <= names
    plan = tmp_path / "plan.json"
    code, out, err = run(capsys, "solve", virtual_scenario_file, "--upper", "dummy",
                         "--lower", "dummy-lower", "-o", plan)
    assert code == 0, err
    doc = json.loads(plan.read_text())
    assert doc["upper"] == "dummy" and len(doc["uavs"]) == 1
    assert doc["stats"]["upper"]["termination"] == "converged"
    assert doc["conflicts"]["after"] == 0
    code, out, err = run(capsys, "validate", virtual_scenario_file, plan)
    assert code == 0, out


def test_dummy_parameters_come_from_its_config(with_dummy, capsys, virtual_scenario_file,
                                               tmp_path):
    """Its config gives the ``--param`` checks; finding nothing is exit 1 (not bad input)."""
    code, _, err = run(capsys, "solve", virtual_scenario_file, "--upper", "dummy", "--param",
                       "fial=true", "-o", tmp_path / "p.json")
    assert code == 2 and "unknown parameter 'fial'; did you mean 'fail'?" in err
    code, _, err = run(capsys, "solve", virtual_scenario_file, "--upper", "dummy", "--param",
                       "fail=3", "-o", tmp_path / "p.json")
    assert code == 2 and "parameter 'fail' must be true or false, got 3" in err
    code, _, err = run(capsys, "solve", virtual_scenario_file, "--upper", "dummy", "--param",
                       "fail=true", "-o", tmp_path / "p.json")
    assert code == 1 and err.count("\n") == 1 and "found no plan" in err, err


def test_dummy_runs_in_the_backend_matrix(with_dummy, small, plans):
    """The matrix's checks, run on the registry as it is now, take the dummy in."""
    from tests.solvers import test_backend_matrix as matrix

    assert "dummy" in matrix.upper_names() and "dummy-lower" in matrix.lower_names()
    matrix.check_upper_alone("dummy", small, plans)
    for lower in matrix.lower_names():
        matrix.check_pair("dummy", lower, small, plans)
    matrix.check_pair("deap", "dummy-lower", small, plans)


# ------------------------------------------------------------------ every backend's result


def _tiny_holding() -> HoldingProblem:
    """Two drones departing at 0 whose departures must differ by more than 5 s."""
    eps = 1e-3
    return HoldingProblem(
        uav_ids=("u1", "u2"), hold_owner=np.array([[0, -1], [1, -1]]),
        event_const=np.zeros(3), event_first=np.array([0, 0, 1]),
        event_last=np.array([0, 1, 2]), disjunctions=np.array([[2, 1, 1, 2]]),
        bounds=np.array([[-5.0 - eps, -5.0 - eps]]), kinds=("leg-leg",), labels=("a / b",),
        hold_cap_s=100.0, horizon_s=10.0)


def _check_result(result: Result, backend: Backend) -> None:
    """The fields every backend's result must have, consistent with each other."""
    assert isinstance(result, Result)
    assert result.solver == backend.name and result.level == backend.level
    assert result.termination in TERMINATIONS and result.solution_status in SOLUTIONS
    assert result.status in STATUSES
    assert result.runtime_s >= 0 and isinstance(result.iterations, int)
    assert result.iterations >= 0
    assert all(len(row) == 3 for row in result.history)
    assert result.has_solution and result.is_feasible(), (result.status, result.message)
    assert math.isfinite(result.objective)
    if result.bound is not None:
        assert result.bound <= result.objective + 1e-6
        assert result.gap == pytest.approx(
            max(0.0, (result.objective - result.bound) / max(abs(result.objective), 1e-9)))
    if result.termination == "optimal":
        assert result.solution_status == "optimal" and result.status == "optimal"
    record = result.to_record()
    json.dumps(record)
    assert record["status"] == result.status and record["termination"] == result.termination


@pytest.mark.parametrize("level", ["upper", "lower"])
def test_every_backend_returns_the_one_result(level):
    """Over the registry as it is at run time: each available backend's result has the
    fields of :class:`Result`, its objective re-scored by the level's evaluator."""
    table = registry.UPPER_BACKENDS if level == "upper" else registry.LOWER_BACKENDS
    ran = []
    for name, backend in table.items():
        if not backend.available():
            continue
        if level == "upper":
            problem = _random_problem(2, 4)
            params = {"population": 20, "generations": 5} if name == "deap" else None
            result = backend.solve(problem, seed=1, time_limit_s=5.0, params=params)
            _check_result(result, backend)
            assert result.evaluation is not None and result.plan is result.solution
            assert result.objective == pytest.approx(evaluate(problem, result.plan).F)
        else:
            problem = _tiny_holding()
            result = backend.solve(problem, time_limit_s=10.0)
            _check_result(result, backend)
            holds = np.array(result.holds_s)
            assert check_holds(problem, holds)[0]
            assert result.objective == pytest.approx(problem.objective(holds))
            assert result.objective == pytest.approx(5.001, abs=2e-3)  # one drone waits
        ran.append(name)
    if not ran:
        pytest.skip(f"no {level} backend available")


def test_every_backend_follows_the_contract():
    """Each registered function takes (problem, config, *, seed, stop[, progress]) and its
    config is a frozen dataclass whose defaults construct."""
    import dataclasses
    import inspect

    for backend in registry.all_backends():
        if not backend.available():
            continue
        params = inspect.signature(backend.entry()).parameters
        assert list(params)[:2] == ["problem", "config"], backend.name
        assert {"seed", "stop"} <= set(params), backend.name
        assert all(params[k].kind is inspect.Parameter.KEYWORD_ONLY for k in ("seed", "stop"))
        if backend.level == "upper":
            assert "progress" in params, backend.name
        cls = backend.config_class()
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen, backend.name
        assert backend.make_config({}) == cls()


def test_config_types_and_ranges():
    """``--param`` values are checked against the config's field types and ranges."""
    deap = registry.get_upper("deap")
    assert deap.make_config({"population": 30.0}).population == 30  # an integral float
    assert deap.make_config({"stall_generations": None}).stall_generations is None
    with pytest.raises(InputError, match="'population' must be an integer or null, got 'many'"):
        deap.make_config({"population": "many"})
    with pytest.raises(InputError, match="unknown parameter 'populaton'; did you mean "
                                         "'population'"):
        deap.make_config({"populaton": 3})
    with pytest.raises(InputError, match="'solver' must be 'highs' or 'cbc'"):
        registry.get_upper("milp").make_config({"solver": "gurobi"})
    with pytest.raises(InputError, match="greedy: unknown parameter 'x'; it takes none"):
        registry.get_lower("greedy").make_config({"x": 1})


def test_time_limit_none_is_the_registry_default():
    """``time_limit_s=None`` is the backend's registry default, for every backend."""
    assert registry.get_upper("deap").default_time_limit_s is None
    assert registry.get_upper("ortools").default_time_limit_s == 10.0
    assert registry.get_upper("milp").default_time_limit_s == 60.0
    assert {b.default_time_limit_s for b in registry.LOWER_BACKENDS.values()} == {60.0}
    assert [n for n, b in registry.UPPER_BACKENDS.items() if b.holds_in_search] == ["deap"]

