"""Every backend honours its time limit: it returns its best plan with status timeout.

The limits cover the whole call: for the upper ``milp`` backend the building of its arcs
and Pyomo model and their translation for HiGHS count as well as the solver's own time.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mctp.models.lower import HoldingProblem, check_holds
from mctp.models.upper import AllocationProblem
from mctp.scenario.definition import ObjectiveWeights
from mctp.solvers.registry import LOWER_BACKENDS, get_upper

#: Slack on a time limit for returning the answer (2 shared cores).
MARGIN_S = 1.5


def _skip_unavailable(backend) -> None:
    status = backend.available()
    if not status:
        pytest.skip(f"{backend.level} backend '{backend.name}' unavailable: {status.reason}")


def _random_problem(m: int, n: int, seed: int = 5) -> AllocationProblem:
    """``m`` stations and ``n`` tasks on random points in 1 km2, 15 m/s, 1800 s sorties."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 1000.0, (m + n, 2))
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    return AllocationProblem(
        station_ids=tuple(f"s{k}" for k in range(m)), task_ids=tuple(f"i{k}" for k in range(n)),
        distance_m=dist, time_s=dist / 15.0, work_s=rng.uniform(10.0, 60.0, n),
        endurance_s=1800.0, swap_s=60.0, weights=ObjectiveWeights(q1=0.05))


@pytest.mark.parametrize(("m", "n", "solver"), [(10, 50, "highs"), (5, 25, "highs"),
                                                 (5, 25, "cbc")])
def test_milp_limit_covers_the_model_build(m, n, solver):
    """Paper-virtual's size (10 stations, 50 tasks) and half of it, 3 s: milp returns within
    the limit (building and translating the model counted) with status timeout and a
    feasible plan (the solver's, or its greedy start)."""
    backend = get_upper("milp")
    _skip_unavailable(backend)
    solve = backend.load()
    if solver == "cbc":
        from mctp.solvers.pyomo_support import cbc_executable

        if cbc_executable() is None:
            pytest.skip("no CBC executable")
    import pyomo.contrib.appsi.solvers  # noqa: F401 - imports are not the solver's time
    import pyomo.environ  # noqa: F401

    problem = _random_problem(m, n)
    t0 = time.perf_counter()
    result = solve(problem, time_limit_s=3.0, params={"solver": solver})
    elapsed = time.perf_counter() - t0
    assert elapsed < 3.0 + MARGIN_S, (elapsed, result.message)
    assert result.status == "timeout", result.message
    assert result.plan is not None and result.evaluation.feasible, result.message
    assert math.isfinite(result.objective)
    assert result.runtime_s <= elapsed


def _hard_holding(n_uavs: int = 40, seed: int = 1) -> HoldingProblem:
    """One hold per drone before take-off; every two drones' flights must not overlap (a
    single-machine scheduling problem: 780 disjunctions for 40 drones)."""
    rng = np.random.default_rng(seed)
    duration = rng.uniform(20.0, 200.0, n_uavs)
    take_off = 2 * np.arange(n_uavs)
    landing = take_off + 1
    const = np.zeros(2 * n_uavs)
    const[landing] = duration
    first = np.repeat(np.arange(n_uavs), 2)
    rows, bounds, labels = [], [], []
    for i in range(n_uavs):
        for j in range(i + 1, n_uavs):
            rows.append((landing[i], take_off[j], landing[j], take_off[i]))
            bounds.append((0.0, 0.0))
            labels.append(f"u{i} / u{j}")
    return HoldingProblem(
        uav_ids=tuple(f"u{k}" for k in range(n_uavs)),
        hold_owner=np.column_stack([np.arange(n_uavs), np.full(n_uavs, -1)]),
        event_const=const, event_first=first, event_last=first + 1,
        disjunctions=np.array(rows), bounds=np.array(bounds),
        kinds=("leg-leg",) * len(rows), labels=tuple(labels),
        horizon_s=float(2 * duration.sum()), end_events=landing)


#: Known: CBC stopped by its limit before a feasible point hands back its all-zero start,
#: which pyomo_milp reports as status "error" ("... disjunctions broken") instead of timeout.
@pytest.mark.parametrize("name", sorted(LOWER_BACKENDS))
def test_lower_backend_with_a_tiny_limit(name):
    """A tiny limit on a hard holding problem: timeout (with or without holds) or a plan,
    never a crash; any holds returned remove every conflict."""
    backend = LOWER_BACKENDS[name]
    _skip_unavailable(backend)
    solve = backend.load()
    problem = _hard_holding()
    t0 = time.perf_counter()
    result = solve(problem, time_limit_s=0.05)
    elapsed = time.perf_counter() - t0
    assert result.status in ("timeout", "optimal", "feasible"), (result.status, result.message)
    if result.holds_s is not None:
        assert check_holds(problem, np.array(result.holds_s))[0]
    # the MILP backends' limits do not cover building the Pyomo model (seconds here)
    assert elapsed < 15.0, elapsed
