"""The exact MILP of the upper level against a brute-force enumerator on tiny instances."""

from __future__ import annotations

import itertools
import math
import time
from importlib.util import find_spec

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute, evaluate
from mctp.scenario.definition import ObjectiveWeights
from mctp.solvers.pyomo_support import cbc_executable
from mctp.solvers.registry import get_upper
from mctp.solvers.upper import milp

needs_highs = pytest.mark.skipif(find_spec("pyomo") is None or find_spec("highspy") is None,
                                 reason="pyomo and highspy are needed for the MILP")

# ----------------------------------------------------------------------- instances


def random_problem(seed: int, n_tasks: int, n_stations: int, *, tightness: float | None = None,
                   closed: bool = False, weights: ObjectiveWeights | None = None,
                   swap_s: float = 30.0, min_uavs: int = 1,
                   max_uavs: int | None = None) -> AllocationProblem:
    """Random points in a 1 km square, 10 m/s, work 10-60 s.

    ``tightness`` sets the endurance to that multiple of the longest single-task
    sortie (the hardest task's shortest station-task-station sortie); ``None`` means no
    endurance limit.
    """
    rng = np.random.default_rng(seed)
    m, n = n_stations, n_tasks
    xy = rng.uniform(0.0, 1000.0, (m + n, 2))
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    tt = dist / 10.0
    work = rng.uniform(10.0, 60.0, n)
    endurance = math.inf
    if tightness is not None:
        single = [tt[:m, m + j].min() + work[j] + tt[m + j, :m].min() for j in range(n)]
        endurance = tightness * max(single)
    return AllocationProblem(
        station_ids=tuple(f"s{k}" for k in range(m)), task_ids=tuple(f"t{k}" for k in range(n)),
        distance_m=dist, time_s=tt, work_s=work, endurance_s=endurance, swap_s=swap_s,
        weights=weights or ObjectiveWeights(q1=0.05, q2=1.0, q3=1.0, q4=0.0),
        min_uavs=min_uavs, max_uavs=max_uavs, closed=closed)


# ----------------------------------------------------------------------- brute force


def _route_options(problem: AllocationProblem, start: int, seq: tuple[int, ...], end: int,
                   max_chain: int | None,
                   fleet: tuple[int, ...]) -> list[tuple[float, float, tuple[int, ...]]]:
    """Every non-dominated way to fly ``start -> seq -> end`` with recharge stops.

    Exhaustive over recharge insertions: in each gap (start to first task, task to task,
    last task to end) a chain of up to ``max_chain`` swaps (any length when ``None``) at
    stations of the flying ``fleet`` (an idle drone blocks its station). Partial routes
    are dropped only when another one at the same place is no worse in distance, time
    and sortie so far. Returns ``(distance, time, stops)``.
    """
    m = problem.n_stations
    d, t, w = problem.distance_m, problem.time_s, problem.work_s
    E, swap = problem.endurance_s, problem.swap_s
    chain = math.inf if max_chain is None else max_chain

    def no_worse(b, a):  # b is at least as good as a
        return b[0] <= a[0] + 1e-9 and b[1] <= a[1] + 1e-9 and b[2] <= a[2] + 1e-9

    # a label: (distance, time, sortie so far, location, stops, swaps in this gap)
    labels = [(0.0, 0.0, 0.0, start, (), 0)]
    for target in (*seq, end):
        stay = w[target - m] if target >= m else 0.0
        arrived, frontier, at_station = [], list(labels), []
        while frontier:
            dist, tim, sortie, at, stops, hops = frontier.pop()
            if sortie + t[at, target] + stay <= E + 1e-9:
                arrived.append((dist + d[at, target], tim + t[at, target] + stay,
                                sortie + t[at, target] + stay, target,
                                (*stops, target) if target >= m else stops, 0))
            if hops >= chain:
                continue
            for s in fleet:
                if s == at or sortie + t[at, s] > E + 1e-9:
                    continue
                lab = (dist + d[at, s], tim + t[at, s] + swap, 0.0, s, (*stops, s), hops + 1)
                if any(k[3] == s and k[5] <= lab[5] and no_worse(k, lab) for k in at_station):
                    continue
                at_station.append(lab)
                frontier.append(lab)
        labels = []
        for lab in sorted(arrived, key=lambda z: (z[0], z[1], z[2])):
            if not any(no_worse(k, lab) for k in labels):
                labels.append(lab)
    return [(lab[0], lab[1], lab[4]) for lab in labels]


def brute_force(problem: AllocationProblem,
                max_chain: int | None = 1) -> tuple[float, AllocationPlan]:
    """The optimal F and a plan, by enumeration.

    Enumerates which drones fly, every ordered split of the tasks among them, every end
    permutation (identity when closed) and, per route, every non-dominated recharge
    insertion with at most ``max_chain`` swaps in a row (1 is the MILP's rule; ``None``
    allows any chain, a superset of every plan).
    """
    m, n = problem.n_stations, problem.n_tasks
    c1, c2, c3 = (problem.objective(*e) for e in np.eye(4)[:3])
    memo: dict = {}
    best, best_plan = math.inf, None
    for k in range(problem.min_uavs, problem.max_uavs + 1):
        for fleet in itertools.combinations(range(m), k):
            ends_options = [fleet] if problem.closed else list(itertools.permutations(fleet))
            for perm in itertools.permutations(range(m, m + n)):
                for cuts in itertools.combinations(range(1, n), k - 1):
                    bounds = (0, *cuts, n)
                    seqs = [perm[bounds[i]:bounds[i + 1]] for i in range(k)]
                    for ends in ends_options:
                        options = []
                        for v, seq, e in zip(fleet, seqs, ends, strict=True):
                            key = (v, seq, e, fleet)
                            if key not in memo:
                                memo[key] = _route_options(problem, v, seq, e, max_chain,
                                                           fleet)
                            options.append(memo[key])
                        for combo in itertools.product(*options):
                            value = (c1 * k + c2 * sum(c[0] for c in combo)
                                     + c3 * max(c[1] for c in combo))
                            if value < best - 1e-12:
                                best = value
                                best_plan = AllocationPlan(tuple(
                                    UavRoute(v, c[2], e)
                                    for v, c, e in zip(fleet, combo, ends, strict=True)))
    return best, best_plan


# ----------------------------------------------------------------------- tests

CASES = [
    # seed, tasks, stations, endurance tightness, other problem options
    (0, 5, 2, None, {}),
    (1, 5, 3, 1.3, {}),
    (2, 6, 2, 1.15, {}),
    (3, 4, 3, 1.05, {}),
    (4, 5, 2, 1.6, {"closed": True}),
    (5, 5, 3, None, {"closed": True}),
    (6, 5, 3, 1.2, {"weights": ObjectiveWeights(q1=1.0, q2=1.0, q3=1.0, q4=0.0)}),
    (7, 4, 3, None, {"min_uavs": 3}),
    (8, 5, 3, 1.3, {"max_uavs": 1, "swap_s": 0.0}),
    (9, 5, 2, 1.1, {"weights": ObjectiveWeights(q1=0.0, q2=0.0, q3=1.0, q4=0.0)}),
]


_SOLVED: dict[int, tuple] = {}


def solved_case(k: int) -> tuple[AllocationProblem, float, AllocationPlan]:
    """Case ``k`` of CASES with its brute-force optimum (one swap per gap), cached."""
    if k not in _SOLVED:
        seed, n, m, tight, options = CASES[k]
        problem = random_problem(seed, n, m, tightness=tight, **options)
        _SOLVED[k] = (problem, *brute_force(problem, max_chain=1))
    return _SOLVED[k]


@needs_highs
@pytest.mark.parametrize("k", range(len(CASES)))
def test_milp_equals_brute_force(k):
    """On tiny instances the MILP's optimum F equals enumeration's and its plan is feasible."""
    problem, expected, plan = solved_case(k)
    check = evaluate(problem, plan)
    assert check.feasible, check.violations
    assert math.isclose(check.F, expected, rel_tol=1e-9)
    res = get_upper("milp").solve(problem, time_limit_s=60)
    assert res.status == "optimal", res.message
    assert res.evaluation.feasible, res.evaluation.violations
    assert res.objective == pytest.approx(expected, rel=1e-6)
    assert res.bound <= res.objective + 1e-9
    assert res.bound == pytest.approx(res.objective, rel=1e-6)


def test_brute_force_cases_need_recharges():
    """The tight-endurance cases really make the optimum swap batteries (the test can bite)."""
    swaps = 0
    for k, (_, _, m, tight, _) in enumerate(CASES):
        if tight is not None and tight < 1.35:
            swaps += sum(s < m for r in solved_case(k)[2].routes for s in r.stops)
    assert swaps >= 4


@needs_highs
def test_milp_needs_the_recharge_arcs():
    """Forbidding swaps makes a tight instance infeasible; allowing them solves it."""
    problem = random_problem(3, 4, 3, tightness=1.05, max_uavs=1)
    assert get_upper("milp").solve(problem, params={"max_recharges": 0}).status == "infeasible"
    res = get_upper("milp").solve(problem)
    assert res.status == "optimal"
    assert any(s < 3 for r in res.plan.routes for s in r.stops)
    assert all(x <= problem.endurance_s + 1e-6 for x in res.evaluation.sorties_s[0])


@needs_highs
def test_milp_unservable_task_is_infeasible():
    """A task that no sortie can reach is reported infeasible without a plan."""
    problem = random_problem(0, 4, 2, tightness=0.9)
    res = get_upper("milp").solve(problem)
    assert res.status == "infeasible"
    assert res.plan is None and res.evaluation is None
    assert "fits no sortie" in res.message


@needs_highs
def test_milp_time_limit_is_honoured():
    """A hard 11-task instance stops near its time limit with a feasible plan and a bound."""
    problem = random_problem(11, 11, 3, tightness=1.5)
    t0 = time.perf_counter()
    res = get_upper("milp").solve(problem, time_limit_s=2.0)
    assert time.perf_counter() - t0 < 2.0 + 1.5
    assert res.status in ("timeout", "optimal")
    if res.plan is not None:
        assert res.evaluation.feasible
        assert res.bound is None or res.bound <= res.objective + 1e-9


def test_milp_rejects_unknown_parameters():
    """Unknown params name the key and the valid ones."""
    problem = random_problem(0, 3, 2)
    with pytest.raises(InputError, match="unknown parameter 'colour'.*max_recharges"):
        get_upper("milp").solve(problem, params={"colour": 1})
    with pytest.raises(InputError, match="'solver' must be"):
        get_upper("milp").solve(problem, params={"solver": "gurobi"})


@pytest.mark.skipif(cbc_executable() is None, reason="no CBC executable")
def test_milp_cbc_agrees_with_highs():
    """CBC, when present, finds the same optimum as HiGHS."""
    problem, expected, _ = solved_case(3)
    res = get_upper("milp").solve(problem, params={"solver": "cbc"})
    assert res.status == "optimal", res.message
    assert res.evaluation.feasible
    assert res.objective == pytest.approx(expected, rel=1e-6)


@pytest.mark.skipif(cbc_executable() is None, reason="no CBC executable")
def test_a_cbc_crash_on_the_mip_start_is_run_again_without_it(monkeypatch):
    """CBC can crash on a MIP start: the run is repeated once without the start, and its
    plan is CBC's optimum as when it does not crash."""
    from pyomo.common.errors import ApplicationError
    from pyomo.solvers.plugins.solvers.CBCplugin import CBCSHELL

    problem, f_opt, _ = solved_case(0)
    real, calls = CBCSHELL.solve, []

    def crash_once(self, *args, **kwds):
        calls.append(kwds.get("warmstart"))
        if len(calls) == 1:
            raise ApplicationError("Solver (cbc) did not exit normally")
        return real(self, *args, **kwds)

    monkeypatch.setattr(CBCSHELL, "solve", crash_once)
    res = get_upper("milp").solve(problem, params={"solver": "cbc"})
    assert calls == [True, False]
    assert res.status == "optimal" and math.isclose(res.objective, f_opt, rel_tol=1e-6)


def test_milp_is_registered():
    """The registry's 'milp' backend is this module's solve."""
    assert get_upper("milp").entry() is milp.solve
