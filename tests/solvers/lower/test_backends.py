"""Lower level: backends agree, greedy is never better, brute force, grid against exact."""

from __future__ import annotations

import dataclasses
import itertools
import random

import numpy as np
import pytest

from mctp.geometry.conflicts.offsets import conflict_report
from mctp.models.lower import build_holding_problem, check_holds
from mctp.models.upper import AllocationPlan, UavRoute
from mctp.plans.schedule import build_schedule, timelines
from mctp.plans.state_time import state_time_graph
from mctp.plans.validate import validate
from mctp.solvers.registry import get_lower
from tests.solvers.lower.setting import separated_setting

EXACT = ("highs", "cbc", "cpsat")


@pytest.fixture(scope="module")
def setting(virtual_scenario, virtual_flight_data):
    """Paper-virtual with a 40 m separation (more conflicts), its problem and leg cache."""
    return separated_setting(virtual_scenario, virtual_flight_data)


def random_plan(rng: random.Random, problem, drones: int, per: int) -> AllocationPlan:
    """``drones`` routes of ``per`` random tasks, ending on the stations they vacated (a
    drone that does not fly stays parked on its own)."""
    m, n = problem.n_stations, problem.n_tasks
    starts = rng.sample(range(m), drones)
    ends = rng.sample(starts, drones)
    tasks = rng.sample(range(n), drones * per)
    return AllocationPlan(tuple(
        UavRoute(starts[d], tuple(m + t for t in tasks[d * per:(d + 1) * per]), ends[d])
        for d in range(drones)))


def solve(name: str, holding):
    """Run lower backend ``name`` on ``holding``."""
    backend = get_lower(name)
    if not backend.available():
        pytest.skip(f"{name}: {backend.available().reason}")
    return backend.load()(holding, time_limit_s=30)


@pytest.mark.parametrize("mode", ["exact", "grid"])
def test_backends_agree_on_random_plans(setting, mode):
    """HiGHS, CBC and CP-SAT reach one optimum; greedy is feasible and never better."""
    scenario, problem, xyz, cache, data = setting
    rules = dataclasses.replace(scenario.conflicts, mode=mode)
    rng = random.Random(11)
    conflicting = tried = 0
    for _ in range(40):
        plan = random_plan(rng, problem, 4, 3)
        holding = build_holding_problem(problem, plan, cache, xyz, rules)
        zero_ok = check_holds(holding, np.zeros(holding.n_holds))[0]
        if zero_ok and tried >= 2 or conflicting >= 4:
            continue  # two conflict-free plans suffice; the rest should conflict
        conflicting += not zero_ok
        tried += 1
        results = {name: solve(name, holding) for name in (*EXACT, "greedy")}
        best = results["highs"].objective
        for name in EXACT:
            assert results[name].status == "optimal", (name, results[name].message)
            assert check_holds(holding, np.array(results[name].holds_s))[0]
        assert results["cbc"].objective == pytest.approx(best, abs=1e-4)
        # CP-SAT rounds to 1 ms units conservatively (exact in grid mode: whole steps)
        slack = 0.0 if mode == "grid" else 2e-3 * holding.n_holds
        assert best - 1e-6 <= results["cpsat"].objective <= best + slack + 1e-6
        greedy = results["greedy"]
        assert greedy.status == "feasible" and greedy.bound is None
        assert check_holds(holding, np.array(greedy.holds_s))[0]
        assert greedy.objective >= best - 1e-6
        if mode == "grid":
            for result in results.values():
                steps = np.array(result.holds_s) / rules.dt_s
                assert np.allclose(steps, np.rint(steps))
        # the optimal holds leave no conflict under the independent validator
        schedule = build_schedule(problem, plan, data.leg, xyz,
                                  holds_s=holding.plan_holds(results["highs"].holds_s))
        if mode == "exact":
            report = validate(dataclasses.replace(scenario, conflicts=rules), schedule)
            assert not [v for v in report.violations if v.rule in ("separation", "stations")]
    assert conflicting >= 3, "the random plans should exercise the lower level"


def _pin_holds(holding, keep: set[int]):
    """The same problem with every hold outside ``keep`` forced to zero (linear rows)."""
    rows, bounds = list(map(tuple, holding.linear)), list(holding.linear_bounds)
    for g in range(holding.n_holds):
        if g in keep:
            continue
        with_g = np.flatnonzero((holding.event_last == g + 1) & (holding.event_first <= g))
        without = np.flatnonzero((holding.event_last == g) & (holding.event_first <= g - 1)
                                 & (holding.event_first == holding.event_first[with_g[0]]))
        x, y = int(with_g[0]), int(without[0])
        rows.append((x, y))
        bounds.append(float(holding.event_const[x] - holding.event_const[y]))
    return dataclasses.replace(holding, linear=np.array(rows, dtype=np.int64),
                               linear_bounds=np.array(bounds))


def _sampled_clear(scenario, a, b, offset: float, dt: float = 0.01) -> bool:
    """Independent check: drone B delayed by ``offset`` (A by ``-offset``) keeps clear.

    Samples both whole timelines every ``dt`` while each is off the ground (flying or at a
    task), and checks station occupancy from the visits.
    """
    shift_a, shift_b = max(0.0, -offset), max(0.0, offset)
    va, vb = a.visits, b.visits
    start = max(va[0].depart_s + shift_a, vb[0].depart_s + shift_b)
    end = min(va[-1].arrive_s + shift_a, vb[-1].arrive_s + shift_b)
    if end > start:
        t = np.arange(start, end, dt)
        pa = a.trajectory.position_at(t - shift_a)
        pb = b.trajectory.position_at(t - shift_b)
        grounded_a = _at_station(va, t - shift_a)
        grounded_b = _at_station(vb, t - shift_b)
        close = np.linalg.norm(pa - pb, axis=1) <= scenario.conflicts.separation_m
        if (close & ~grounded_a & ~grounded_b).any():
            return False
    for sa in _station_stays(va, shift_a):
        for sb in _station_stays(vb, shift_b):
            if sa[0] == sb[0] and sa[1] <= sb[2] and sb[1] <= sa[2]:
                return False
    return True


def _at_station(visits, t: np.ndarray) -> np.ndarray:
    """Whether the drone is on a station (parked, recharging) at times ``t``."""
    out = np.zeros(t.shape, dtype=bool)
    for v in visits:
        if v.kind == "station":
            out |= (t >= v.arrive_s) & (t <= (np.inf if v.depart_s is None else v.depart_s))
    return out


def _station_stays(visits, shift: float):
    """``(station, from, to)`` of every station stay, shifted."""
    for k, v in enumerate(visits):
        if v.kind != "station":
            continue
        arrive = 0.0 if k == 0 else v.arrive_s + shift
        depart = np.inf if v.depart_s is None else v.depart_s + shift
        yield v.node, arrive, depart


def test_exact_mode_equals_brute_force_on_tiny_plans(setting):
    """Two drones, take-off holds only: the MILP's optimum is the smallest clear delay.

    The brute force scans the delay of one drone against the other every 0.01 s and
    checks each by sampling the trajectories every 0.01 s, sharing nothing with the
    forbidden-set code; the optimum is the smallest |delay| that is clear.
    """
    scenario, problem, xyz, cache, data = setting
    rng = random.Random(5)
    checked = 0
    for _ in range(40):
        plan = random_plan(rng, problem, 2, 1)
        holding = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        if check_holds(holding, np.zeros(holding.n_holds))[0]:
            continue
        takeoff = {g for g in range(holding.n_holds) if holding.hold_owner[g, 1] == -1}
        pinned = _pin_holds(holding, takeoff)
        result = solve("highs", pinned)
        if result.status != "optimal":
            continue
        zero = build_schedule(problem, plan, data.leg, xyz)
        a, b = zero.uavs
        delays = np.round(np.arange(0.0, 120.0, 0.01), 2)
        best = next((d for d in delays if _sampled_clear(scenario, a, b, d)
                     or _sampled_clear(scenario, a, b, -d)), None)
        assert best is not None
        assert result.objective == pytest.approx(best, abs=0.03)
        checked += 1
        if checked == 3:
            break
    assert checked >= 2


def test_grid_mode_equals_brute_force_on_tiny_plans(setting):
    """Grid mode: the optimum over holds in whole 10 s steps equals enumeration of them all.

    Enumeration judges each hold vector by the paper's state-time graph (positions at
    every 10 s step) and by station occupancy, not by the holding model.
    """
    scenario, problem, xyz, cache, data = setting
    rules = dataclasses.replace(scenario.conflicts, mode="grid")
    grid_scenario = dataclasses.replace(scenario, conflicts=rules)
    rng = random.Random(3)
    checked = 0
    for _ in range(60):
        plan = random_plan(rng, problem, 2, 1)
        holding = build_holding_problem(problem, plan, cache, xyz, rules)
        if check_holds(holding, np.zeros(holding.n_holds))[0]:
            continue
        result = solve("highs", holding)
        assert result.status == "optimal"
        best = None
        steps = range(0, 7)
        for combo in sorted(itertools.product(steps, repeat=holding.n_holds), key=sum):
            total = 10.0 * sum(combo)
            if best is not None and total > best:
                break
            holds = holding.plan_holds(10.0 * np.array(combo))
            schedule = build_schedule(problem, plan, data.leg, xyz, holds_s=holds)
            graph = state_time_graph(schedule, rules.dt_s)
            if graph.grid_conflicts(rules):
                continue
            a, b = schedule.uavs
            stays_clear = all(not (sa[0] == sb[0] and sa[1] <= sb[2] and sb[1] <= sa[2])
                              for sa in _station_stays(a.visits, 0.0)
                              for sb in _station_stays(b.visits, 0.0))
            if stays_clear:
                best = total
        if best is None:
            continue  # the optimum needs more than 60 s per hold: outside the enumeration
        assert result.objective == pytest.approx(best)
        checked += 1
        if checked == 3:
            break
    assert checked >= 2
    del grid_scenario


def test_grid_misses_a_conflict_that_exact_mode_removes(setting):
    """A plan the 10 s grid calls conflict-free has a real conflict; exact holds remove it."""
    scenario, problem, xyz, cache, data = setting
    grid = dataclasses.replace(scenario.conflicts, mode="grid")
    rng = random.Random(1)
    for _ in range(60):
        plan = random_plan(rng, problem, 4, 3)
        grid_problem = build_holding_problem(problem, plan, cache, xyz, grid)
        grid_holds = grid_problem.plan_holds(np.zeros(grid_problem.n_holds))
        if not check_holds(grid_problem, np.zeros(grid_problem.n_holds))[0]:
            continue
        schedule = build_schedule(problem, plan, data.leg, xyz, holds_s=grid_holds)
        assert not state_time_graph(schedule, grid.dt_s).grid_conflicts(grid)
        real = conflict_report(timelines(schedule), scenario.conflicts)
        if real.count == 0:
            continue
        # the grid-mode plan (its rounding waits included) is what exact mode starts from
        exact = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        result = solve("highs", exact)
        assert result.status == "optimal" and result.objective > 0
        fixed = build_schedule(problem, plan, data.leg, xyz,
                               holds_s=exact.plan_holds(result.holds_s))
        assert conflict_report(timelines(fixed), scenario.conflicts).count == 0
        report = validate(scenario, fixed)
        assert not [v for v in report.violations if v.rule in ("separation", "stations")]
        return
    pytest.fail("no plan found that the grid calls conflict-free but is not")


def test_holds_keep_every_sortie_within_endurance(virtual_scenario, virtual_flight_data):
    """With a tight endurance the holds respect it (recharges in the plan), by the validator.

    The search is hold-free (``loop_lower="none"``): with holds in its fitness the GA finds
    plans here that need none, and the holds would go untested."""
    from mctp.pipeline.bilevel import solve as solve_all

    scenario = dataclasses.replace(virtual_scenario, uav=dataclasses.replace(
        virtual_scenario.uav, endurance_s=200.0))
    holding_seen = 0.0
    for lower in ("highs", "greedy"):
        schedule = solve_all(scenario, "deap", lower, seed=1, flight_data=virtual_flight_data,
                             params={"population": 30, "generations": 20}, loop_lower="none")
        assert schedule.conflicts["after"] == 0
        assert validate(scenario, schedule).valid
        holding_seen += schedule.objective["f4_hold_s"]
        assert any(v.kind == "station" and v.work_s > 0 for u in schedule.uavs
                   for v in u.visits[1:-1])
    assert holding_seen > 0


def test_makespan_tie_break_keeps_the_total_hold(setting):
    """A small makespan weight never raises the least total hold and never lengthens the
    makespan."""
    scenario, problem, xyz, cache, data = setting
    rng = random.Random(11)
    for _ in range(10):
        plan = random_plan(rng, problem, 4, 3)
        plain = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        if check_holds(plain, np.zeros(plain.n_holds))[0]:
            continue
        tie = dataclasses.replace(plain, makespan_weight=1e-3)
        a, b = solve("highs", plain), solve("highs", tie)
        finish = [float(p.events(np.array(r.holds_s))[p.end_events].max())
                  for p, r in ((plain, a), (tie, b))]
        assert sum(b.holds_s) == pytest.approx(sum(a.holds_s), abs=0.5)
        assert finish[1] <= finish[0] + 1e-6
        return
    pytest.skip("no conflicting plan drawn")
