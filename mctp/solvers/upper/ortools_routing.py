"""The upper level as an OR-Tools routing model, searched by guided local search.

Encoding (every plan the model admits passes :func:`mctp.models.upper.evaluate`):

*Vehicles.* One vehicle per station, starting at its own start node ``S_v`` and ending
at its own sink node ``Z_v``. *Tasks.* One mandatory node per task.

*End stations (open case).* One mandatory node ``E_s`` per station whose only allowed
successors are the sinks, while task and recharge nodes may not go to a sink directly
(both by restricting the ``NextVar`` domains): every route finishes ``... -> E_s -> Z_v``
with exactly one end-station node, and as the ``m`` vehicles share the ``m`` end-station
nodes, the ends form a bijection. An idle drone is the route ``S_v -> E_v -> Z_v`` at
zero cost (``S_v -> E_s`` with ``s != v`` is forbidden), so the end stations of the
drones that fly are exactly a permutation of their start stations. In the closed case
there are no ``E`` nodes: ``Z_v`` stands for station ``v`` itself and an idle drone is
the empty route.

*Recharge.* ``recharge_copies`` optional nodes per station (a disjunction each, zero
penalty). A "battery" dimension holds the sortie time *left*: it starts full
(``endurance_s``), every arc subtracts its flight time plus the work of the task it
leaves, cumuls stay in ``[0, endurance]``; slack is zero everywhere except at recharge
copies, where the constraint ``cumul + slack <= endurance`` lets the battery be refilled
(at most to full). Battery transits are rounded up, so rounding never admits an
over-long sortie. The time dimension adds ``swap_s`` on leaving a copy. A copy of
station ``s`` may be active only if drone ``s`` flies (no swap where an idle drone is
parked). Chains of swaps and a relocation to another station before the first task are
allowed; a "tasks" count dimension with ``tasks(Z_v) >= flies_v`` forbids a drone that
flies without serving a task.

*Objective.* Integer costs ``K * F`` with ``F = c1 f1 + c2 f2 + c3 f3`` read off
``problem.objective``: each arc costs ``K c2 d``; an arc leaving ``S_v`` for a task or a
copy (the drone takes off) also costs ``K c1`` (f1: the fixed vehicle cost, put on arcs
because open routes are never empty); a global span cost on the "time" dimension
(flight + work + swap, slack 0, starts at 0) charges ``K c3`` per second of makespan
(f3), exactly, as the time unit is chosen so. When ``c2 = 0`` a tiny distance tie-break
(1e-6 per ``D``) keeps the search from being blind on plateaus.

*Fleet bounds.* ``flies_v = (next(S_v) != idle successor)``; ``min_uavs <= sum flies_v
<= max_uavs`` is posted as a constraint when not implied.

*Search.* Local search hardly changes how many drones fly under a makespan cost, so
the time limit is shared by a small portfolio of starts, each improved by the
metaheuristic (default guided local search): the first-solution strategy (default
``PATH_CHEAPEST_ARC``), then greedy closed tours on fleets of about the size where one
more drone stops paying for itself, and, when ``max_uavs < m``, on other fleets of that
size; the best plan by :func:`~mctp.models.upper.evaluate` wins. GLS never proves
optimality, so the status is ``timeout`` when the time limit stopped the search
(``feasible`` when a solution limit or an exhausted neighbourhood did). ``seed`` only
picks fleets at random when there are too many to list; the search is deterministic.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError
from mctp.models.upper import (
    AllocationPlan,
    AllocationProblem,
    UavRoute,
    evaluate,
    unservable_tasks,
)
from mctp.solvers.results import Result, upper_result
from mctp.solvers.stop import StoppingCriterion

log = logging.getLogger(__name__)

#: The time limit without one (the guided local search has no end of its own); the
#: registry lists it as ortools' default.
DEFAULT_LIMIT_S = 10.0



@dataclass(frozen=True)
class OrtoolsConfig:
    """OR-Tools routing's parameters (``--param KEY=VALUE``).

    ``first_solution``: a FirstSolutionStrategy name (any case); ``metaheuristic``: a
    LocalSearchMetaheuristic name; ``recharge_copies``: optional recharge nodes per
    station (``None``: :func:`default_recharge_copies`); ``solution_limit``: stop each
    start after this many solutions (``None``: no limit).
    """

    first_solution: str = "PATH_CHEAPEST_ARC"
    metaheuristic: str = "GUIDED_LOCAL_SEARCH"
    recharge_copies: int | None = None
    solution_limit: int | None = None

    def __post_init__(self) -> None:
        if self.recharge_copies is not None and self.recharge_copies < 0:
            raise InputError(f"ortools: recharge_copies must be >= 0, got "
                             f"{self.recharge_copies}")

#: Cost units per unit of F.
COST_SCALE = 10**9
#: Resolution of the battery dimension: endurance in units.
BATTERY_UNITS = 10**6
#: Span cost coefficient (the time unit is chosen so that it is exact).
SPAN_COEFFICIENT = 10**4
#: Distance weight per ``D`` when F has no distance term.
TIE_BREAK = 1e-6


def _enum_value(enum, name: str, key: str) -> int:
    known = enum.keys()
    names = [k for k in known if k != "UNSET"]
    value = str(name).upper()
    if value not in names:
        raise InputError(f"ortools: parameter '{key}' must be one of {', '.join(names)}, "
                         f"got '{name}'")
    return enum.Value(value)


def default_recharge_copies(problem: AllocationProblem) -> int:
    """Recharge copies per station: enough for the whole work done in sorties from one."""
    if not math.isfinite(problem.endurance_s):
        return 0
    total = problem.time_scale * problem.max_uavs
    return int(min(problem.n_tasks, max(1, math.ceil(total / problem.endurance_s) + 1)))


class _Layout:
    """Node numbering of the routing model and what each node stands for."""

    START, TASK, COPY, END_STATION, SINK = range(5)

    def __init__(self, problem: AllocationProblem, copies: int):
        m, n = problem.n_stations, problem.n_tasks
        self.m, self.n, self.copies, self.open = m, n, copies, not problem.closed
        kinds = [self.START] * m + [self.TASK] * n + [self.COPY] * (m * copies)
        locs = list(range(m)) + list(range(m, m + n)) + [s for s in range(m)
                                                          for _ in range(copies)]
        if self.open:
            kinds += [self.END_STATION] * m
            locs += list(range(m))
        self.first_sink = len(kinds)
        kinds += [self.SINK] * m
        locs += list(range(m)) if not self.open else [-1] * m
        self.kind = np.array(kinds)
        self.loc = np.array(locs)
        self.size = len(kinds)

    def task(self, j: int) -> int:
        return self.m + j

    def copy(self, s: int, r: int) -> int:
        return self.m + self.n + s * self.copies + r

    def end_station(self, s: int) -> int:
        return self.m + self.n + self.m * self.copies + s

    def sink(self, v: int) -> int:
        return self.first_sink + v


def _matrices(problem: AllocationProblem, lay: _Layout):
    """Integer cost, time and battery matrices over the layout's nodes, and a horizon."""
    m = problem.n_stations
    loc = np.where(lay.loc >= 0, lay.loc, 0)
    dist = problem.distance_m[np.ix_(loc, loc)]
    tt = problem.time_s[np.ix_(loc, loc)]
    service = np.zeros(lay.size)
    tasks = lay.kind == lay.TASK
    service[tasks] = problem.work_s[lay.loc[tasks] - m]
    copies = lay.kind == lay.COPY
    service[copies] = problem.swap_s
    c1, c2, c3 = (problem.objective(*e) for e in np.eye(4)[:3])
    if c2 <= 0:
        c2 = TIE_BREAK / problem.distance_scale
    cost = np.rint(COST_SCALE * c2 * dist)
    takeoff = np.zeros((lay.size, lay.size))
    starts = lay.kind == lay.START
    takeoff[np.ix_(starts, tasks | copies)] = np.rint(COST_SCALE * c1)
    cost += takeoff
    # the span coefficient over a time unit is exactly K * c3 per second
    time_unit = SPAN_COEFFICIENT / (COST_SCALE * c3) if c3 > 0 else problem.time_scale * 1e-5
    time_m = np.rint((tt + service[:, None]) / time_unit)
    battery = np.zeros_like(time_m)
    if math.isfinite(problem.endurance_s):
        unit = problem.endurance_s / BATTERY_UNITS
        work = np.where(tasks, service, 0.0)
        battery = -(np.ceil(tt / unit) + np.ceil(work / unit)[:, None])
    # arcs to sinks (open case: from end-station nodes) and idle arcs cost nothing
    zero = np.zeros((lay.size, lay.size), dtype=bool)
    if lay.open:
        zero[:, lay.kind == lay.SINK] = True
        for v in range(m):
            zero[v, lay.end_station(v)] = True
    else:
        for v in range(m):
            zero[v, lay.sink(v)] = True
    for arr in (cost, time_m, battery):
        arr[zero] = 0
    horizon = int(np.abs(time_m).max(axis=1).sum()) + 1
    return cost.astype(np.int64), time_m.astype(np.int64), battery.astype(np.int64), horizon


def _allowed_successors(lay: _Layout, node: int, end_indices: list[int], index) -> list[int]:
    """Routing indices that may follow ``node`` (see the module docstring)."""
    kind, m, n = lay.kind[node], lay.m, lay.n
    tasks = [index(lay.task(j)) for j in range(n)]
    copies_at = {s: [index(lay.copy(s, r)) for r in range(lay.copies)] for s in range(m)}
    if kind == lay.START:
        own = node
        out = tasks + [c for s in range(m) if s != own for c in copies_at[s]]
        out.append(index(lay.end_station(own)) if lay.open else end_indices[own])
        return out
    ends = [index(lay.end_station(s)) for s in range(m)] if lay.open else list(end_indices)
    if kind == lay.TASK:
        return [t for t in tasks if t != index(node)] + \
            [c for s in range(m) for c in copies_at[s]] + ends
    if kind == lay.COPY:
        here = int(lay.loc[node])
        return [index(node)] + tasks + [c for s in range(m) if s != here
                                        for c in copies_at[s]] + ends
    return list(end_indices)  # end-station nodes go to a sink


def _greedy_routes(problem: AllocationProblem, lay: _Layout,
                   fleet: tuple[int, ...]) -> list[list[int]] | None:
    """A simple start for the drones of ``fleet``: closed tours, nearest task first.

    The least busy drone takes the task nearest to it, after swaps at the fleet's
    stations (the quickest chain of them) when its battery cannot take it there and on
    to a landing. Returns the node sequences of every vehicle (idle ones included), or
    None when the greedy gets stuck.
    """
    m, n = problem.n_stations, problem.n_tasks
    t, work, endurance = problem.time_s, problem.work_s, problem.endurance_s
    landing = {j: t[m + j, list(fleet)].min() for j in range(n)}
    routes: dict[int, list[int]] = {v: [] for v in fleet}
    state = {v: [v, 0.0, 0.0] for v in fleet}  # location, sortie, total time
    used = np.zeros(m, dtype=int)
    left = set(range(n))

    def fits(at: int, sortie: float, target: int) -> bool:
        if target >= m:
            j = target - m
            return sortie + t[at, target] + work[j] + landing[j] <= endurance
        return sortie + t[at, target] <= endurance

    def hop(v: int, target: int) -> bool:
        """Swap along the quickest chain of fleet stations after which target fits."""
        cur, sortie, _ = state[v]
        best = {s: (t[cur, s], [s]) for s in fleet
                if s != cur and used[s] < lay.copies and sortie + t[cur, s] <= endurance}
        frontier = list(best)
        while frontier:
            s = min(frontier, key=lambda z: best[z][0])
            frontier.remove(s)
            if fits(s, 0.0, target):
                for r in best[s][1]:
                    routes[v].append(lay.copy(r, int(used[r])))
                    used[r] += 1
                state[v] = [s, 0.0, state[v][2] + best[s][0] + len(best[s][1]) * problem.swap_s]
                return True
            for r in fleet:
                if r == s or r in best[s][1] or t[s, r] > endurance:
                    continue
                if sum(x == r for x in best[s][1]) + used[r] >= lay.copies:
                    continue
                cost = best[s][0] + t[s, r]
                if r not in best or cost < best[r][0]:
                    best[r] = (cost, [*best[s][1], r])
                    if r not in frontier:
                        frontier.append(r)
        return False

    while left:
        v = min(state, key=lambda u: state[u][2] if routes[u] else -1.0)
        cur = state[v][0]
        j = min(left, key=lambda j: t[cur, m + j])
        if not fits(cur, state[v][1], m + j) and not hop(v, m + j):
            return None
        cur, sortie, total = state[v]
        routes[v].append(lay.task(j))
        state[v] = [m + j, sortie + t[cur, m + j] + work[j], total + t[cur, m + j] + work[j]]
        left.discard(j)
    for v in fleet:
        if not routes[v]:
            return None
        cur, sortie, _ = state[v]
        if not fits(cur, sortie, v) and not hop(v, v):
            return None
        if lay.open:
            routes[v].append(lay.end_station(v))
    return [routes[v] if v in routes else ([lay.end_station(v)] if lay.open else [])
            for v in range(m)]


def _candidate_fleets(problem: AllocationProblem, k: int, rng: np.random.Generator,
                      limit: int) -> list[tuple[int, ...]]:
    """Up to ``limit`` fleets of ``k`` stations, those nearest the tasks first."""
    m = problem.n_stations
    order = [int(v) for v in np.argsort(problem.distance_m[:m, m:].sum(axis=1))]
    first = tuple(sorted(order[:k]))
    if math.comb(m, k) <= limit:
        every = [tuple(c) for c in itertools.combinations(range(m), k)]
    else:
        every = {first}
        while len(every) < limit:
            every.add(tuple(sorted(int(v) for v in rng.choice(m, k, replace=False))))
        every = list(every)
    every.sort(key=lambda c: (c != first, sum(order.index(v) for v in c)))
    return every[:limit]


def _starts(problem: AllocationProblem, rng: np.random.Generator) -> list[tuple[str, list]]:
    """The portfolio of starting points, each searched by the metaheuristic in turn.

    Each greedy entry lists candidate fleets; the first one not used yet whose greedy
    tours exist is taken.

    The first-solution strategy, then greedy starts with fleets of about the size where
    one more drone stops paying (``k* = sqrt(c3 T m / c1)``, from the makespan term
    ``c3 T m / k`` against ``c1`` per drone) and of 0.7 ``k*``: local search hardly
    changes how many drones fly under a makespan cost. When ``max_uavs`` binds below
    ``m``, other fleets of that size too (handing a whole route and its swaps to an idle
    drone is out of reach of single moves).
    """
    m = problem.n_stations
    lo, hi = problem.min_uavs, problem.max_uavs
    c1, c3 = problem.objective(1.0, 0.0, 0.0, 0.0), problem.objective(0.0, 0.0, 1.0, 0.0)
    total = problem.time_scale * problem.max_uavs
    k_star = math.sqrt(c3 * total / c1) if c1 > 0 else float(hi)
    k_best = int(min(hi, max(lo, round(min(k_star, hi)))))
    sizes = [k_best, int(min(hi, max(lo, round(0.7 * k_best))))]
    out: list[tuple[str, list]] = [("strategy", [])]
    for k in dict.fromkeys(sizes):
        out.append(("greedy", _candidate_fleets(problem, k, rng, 6)))
    if hi < m:
        out += [("greedy", _candidate_fleets(problem, hi, rng, 8))] * 2
    return out


def _decode(lay: _Layout, routing, manager, solution) -> AllocationPlan:
    routes = []
    for v in range(lay.m):
        index = solution.Value(routing.NextVar(routing.Start(v)))
        stops, end = [], v
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            kind = lay.kind[node]
            if kind in (lay.TASK, lay.COPY):
                stops.append(int(lay.loc[node]))
            elif kind == lay.END_STATION:
                end = int(lay.loc[node])
            index = solution.Value(routing.NextVar(index))
        if any(s >= lay.m for s in stops):
            routes.append(UavRoute(v, tuple(stops), end))
    return AllocationPlan(tuple(routes))


def solve(problem: AllocationProblem, config: OrtoolsConfig | None = None, *, seed: int = 0,
          stop: StoppingCriterion | None = None, progress: bool = False) -> Result:
    """Plan the fleet with OR-Tools routing and guided local search.

    Parameters
    ----------
    problem
        The upper level.
    seed
        Picks candidate fleets at random when there are too many to list (see
        :func:`_starts`); the OR-Tools search itself is deterministic.
    config
        See :class:`OrtoolsConfig`.
    stop
        Its time limit is the wall-clock limit of the whole solve, shared by the starts
        (the registry's default for ortools: 10 s; the search has no end of its own).
    progress
        Log each improving solution at INFO level.

    Returns
    -------
    Result
        The best plan, re-scored by :func:`mctp.models.upper.evaluate`; ``history`` holds
        ``(seconds, solutions so far, F of the integer costs)`` at each improvement and
        ``iterations`` the solutions found over all starts.
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    t0 = time.perf_counter()
    params = dataclasses.asdict(config or OrtoolsConfig())
    limit = None if stop is None else stop.time_limit_s
    limit = DEFAULT_LIMIT_S if limit is None else float(limit)
    first = _enum_value(routing_enums_pb2.FirstSolutionStrategy.Value,
                        params.get("first_solution", "PATH_CHEAPEST_ARC"), "first_solution")
    meta = _enum_value(routing_enums_pb2.LocalSearchMetaheuristic.Value,
                       params.get("metaheuristic", "GUIDED_LOCAL_SEARCH"), "metaheuristic")
    copies = params.get("recharge_copies")
    copies = default_recharge_copies(problem) if copies is None else int(copies)
    if not math.isfinite(problem.endurance_s):
        copies = 0

    def result(termination, plan=None, history=(), iterations=0, message=""):
        ev = evaluate(problem, plan) if plan is not None else None
        return upper_result("ortools", plan, ev, termination, time.perf_counter() - t0,
                            iterations, history=history, message=message)

    bad = unservable_tasks(problem)
    if bad:
        return result("infeasible", message=f"task '{problem.task_ids[bad[0]]}' fits no "
                      "sortie from a station to a station")

    m = problem.n_stations
    lay = _Layout(problem, copies)
    cost, time_m, battery, horizon = _matrices(problem, lay)
    starts = list(range(m))
    sinks = [lay.sink(v) for v in range(m)]
    manager = pywrapcp.RoutingIndexManager(lay.size, m, starts, sinks)
    routing = pywrapcp.RoutingModel(manager)
    solver = routing.solver()

    def index(node: int) -> int:
        return manager.NodeToIndex(node)

    end_indices = [routing.End(v) for v in range(m)]
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(cost.tolist()))
    routing.AddDimension(routing.RegisterTransitMatrix(time_m.tolist()), 0, horizon, True,
                         "time")
    time_dim = routing.GetDimensionOrDie("time")
    if problem.objective(0.0, 0.0, 1.0, 0.0) > 0:
        time_dim.SetGlobalSpanCostCoefficient(SPAN_COEFFICIENT)

    for node in range(lay.size):
        if lay.kind[node] == lay.COPY:
            routing.AddDisjunction([index(node)], 0)
    for node in range(lay.size):
        if lay.kind[node] == lay.SINK:
            continue
        idx = routing.Start(node) if lay.kind[node] == lay.START else index(node)
        routing.NextVar(idx).SetValues(_allowed_successors(lay, node, end_indices, index))

    if math.isfinite(problem.endurance_s):
        routing.AddDimension(routing.RegisterTransitMatrix(battery.tolist()), BATTERY_UNITS,
                             BATTERY_UNITS, False, "battery")
        bat = routing.GetDimensionOrDie("battery")
        for v in range(m):
            bat.CumulVar(routing.Start(v)).SetValue(BATTERY_UNITS)
            bat.SlackVar(routing.Start(v)).SetValue(0)
        for node in range(m, lay.size):
            kind = lay.kind[node]
            if kind == lay.COPY:
                idx = index(node)
                solver.Add(bat.CumulVar(idx) + bat.SlackVar(idx) <= BATTERY_UNITS)
            elif kind != lay.SINK:
                bat.SlackVar(index(node)).SetValue(0)

    idle = [index(lay.end_station(v)) if lay.open else end_indices[v] for v in range(m)]
    flies = [solver.IsDifferentCstVar(routing.NextVar(routing.Start(v)), idle[v])
             for v in range(m)]
    for node in range(lay.size):  # no swap where an idle drone is parked
        if lay.kind[node] == lay.COPY:
            solver.Add(routing.ActiveVar(index(node)) <= flies[int(lay.loc[node])])
    if copies:
        count = routing.RegisterUnaryTransitVector(
            [int(k == lay.TASK) for k in lay.kind.tolist()])
        routing.AddDimension(count, 0, problem.n_tasks, True, "tasks")
        tasks_dim = routing.GetDimensionOrDie("tasks")
        for v in range(m):
            solver.Add(tasks_dim.CumulVar(end_indices[v]) >= flies[v])
    if problem.min_uavs > 1:
        solver.Add(solver.Sum(flies) >= problem.min_uavs)
    if problem.max_uavs < m:
        solver.Add(solver.Sum(flies) <= problem.max_uavs)

    history: list[tuple[float, int, float]] = []
    found = [0]

    def on_solution() -> None:
        found[0] += 1
        value = routing.CostVar().Value() / COST_SCALE
        if not history or value < history[-1][2] - 1e-12:
            history.append((time.perf_counter() - t0, found[0], value))
            if progress:
                log.info("ortools: solution %d, F ~ %.6f at %.2f s", found[0], value,
                         history[-1][0])

    routing.AddAtSolutionCallback(on_solution)
    codes = routing_enums_pb2.RoutingSearchStatus.Value

    def search_parameters(seconds: float, first_only: bool = False):
        sp = pywrapcp.DefaultRoutingSearchParameters()
        sp.first_solution_strategy = first
        sp.local_search_metaheuristic = meta
        sp.time_limit.FromMilliseconds(max(1, int(seconds * 1000)))
        if first_only:
            sp.solution_limit = 1
        elif params.get("solution_limit") is not None:
            sp.solution_limit = int(params["solution_limit"])
        return sp

    def left() -> float:
        return limit - (time.perf_counter() - t0)

    def until(deadline: float) -> float:
        return max(0.01, deadline - time.perf_counter())

    def from_routes(routes: list[list[int]] | None):
        # next variables only (SolveFromAssignment completes and checks the rest);
        # ReadAssignmentFromRoutes would restore under the last search's spent limits
        if routes is None:
            return None
        assignment = routing.solver().Assignment()
        if not routing.RoutesToAssignment(
                [[index(node) for node in route] for route in routes], True, True, assignment):
            return None
        return assignment

    rng = np.random.default_rng(seed)
    starts = _starts(problem, rng)
    best, best_f, status_code, how = None, math.inf, None, ""
    first_status = None
    tried: set[tuple[int, ...]] = set()
    for number, (kind, fleets) in enumerate(starts):
        if best is not None and left() <= 0.02:
            break
        deadline = time.perf_counter() + left() / (len(starts) - number)
        solution, label = None, ""
        if kind == "strategy":
            first_try = routing.SolveWithParameters(
                search_parameters(0.3 * until(deadline), True))
            first_status = routing.status()
            if first_try is not None:
                label = "first solution by " + str(
                    params.get("first_solution", "PATH_CHEAPEST_ARC")).upper()
                plan = _decode(lay, routing, manager, first_try)
                solution = routing.SolveFromAssignmentWithParameters(
                    first_try, search_parameters(until(deadline)))
                if solution is None:  # keep the checked first solution
                    value = evaluate(problem, plan).F
                    if value < best_f:
                        best, best_f, status_code, how = plan, value, first_status, label
        else:
            for fleet in fleets:
                routes = None if fleet in tried else _greedy_routes(problem, lay, fleet)
                start = from_routes(routes)
                if start is not None:
                    tried.add(fleet)
                    label = f"greedy start on stations {list(fleet)}"
                    solution = routing.SolveFromAssignmentWithParameters(
                        start, search_parameters(until(deadline)))
                    break
        if solution is not None:
            plan = _decode(lay, routing, manager, solution)
            value = evaluate(problem, plan).F
            if value < best_f - 1e-12:
                best, best_f, status_code, how = plan, value, routing.status(), label
    if best is None and first_status != codes.ROUTING_INFEASIBLE:
        # last resort: greedy starts on other fleets until one passes the model
        fleets = [f for k in range(problem.max_uavs, problem.min_uavs - 1, -1)
                  for f in _candidate_fleets(problem, k, rng, 3)]
        for fleet in fleets:
            start = from_routes(_greedy_routes(problem, lay, fleet))
            solution = None if start is None else routing.SolveFromAssignmentWithParameters(
                start, search_parameters(max(0.05, left())))
            if solution is not None:
                best = _decode(lay, routing, manager, solution)
                status_code, how = routing.status(), f"greedy start on stations {list(fleet)}"
                break
    if best is None:
        if first_status == codes.ROUTING_INFEASIBLE:
            return result("infeasible", iterations=found[0], message="OR-Tools proved the "
                          f"model infeasible ({copies} recharge copies per station)")
        return result("error", iterations=found[0], message="no plan found (status "
                      f"{codes.Name(routing.status())}, {copies} recharge copies per station)")
    plan = best
    if status_code == codes.ROUTING_OPTIMAL:
        status = "optimal"
    elif params.get("solution_limit") is not None and found[0] >= params["solution_limit"]:
        status = "iteration_limit"
    elif time.perf_counter() - t0 >= 0.95 * limit or status_code in (
            codes.ROUTING_PARTIAL_SUCCESS_LOCAL_OPTIMUM_NOT_REACHED,
            codes.ROUTING_FAIL_TIMEOUT):
        status = "time_limit"
    else:
        status = "converged"
    return result(status, plan, history, found[0],
                  f"{codes.Name(status_code)}; {how}; {copies} recharge copies per station")
