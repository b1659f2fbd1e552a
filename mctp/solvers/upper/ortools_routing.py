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


# ---------------------------------------------------------------- the solve's settings


@dataclass(frozen=True)
class _Settings:
    """What one solve reads off its config and stop criterion.

    ``limit_s``: the wall-clock limit of the whole solve; ``first`` and ``meta``: the
    OR-Tools enum values of the first-solution strategy (named ``first_name``) and the
    metaheuristic; ``copies``: recharge copies per station (0 without an endurance).
    """

    limit_s: float
    first: int
    first_name: str
    meta: int
    copies: int
    solution_limit: int | None


def _settings(problem: AllocationProblem, config: OrtoolsConfig | None,
              stop: StoppingCriterion | None) -> _Settings:
    """The settings of a solve; raises InputError on an unknown strategy name."""
    from ortools.constraint_solver import routing_enums_pb2

    params = dataclasses.asdict(config or OrtoolsConfig())
    limit = None if stop is None else stop.time_limit_s
    limit = DEFAULT_LIMIT_S if limit is None else float(limit)
    first_name = params.get("first_solution", "PATH_CHEAPEST_ARC")
    first = _enum_value(routing_enums_pb2.FirstSolutionStrategy.Value, first_name,
                        "first_solution")
    meta = _enum_value(routing_enums_pb2.LocalSearchMetaheuristic.Value,
                       params.get("metaheuristic", "GUIDED_LOCAL_SEARCH"), "metaheuristic")
    copies = params.get("recharge_copies")
    copies = default_recharge_copies(problem) if copies is None else int(copies)
    if not math.isfinite(problem.endurance_s):
        copies = 0
    solution_limit = params.get("solution_limit")
    return _Settings(limit, first, str(first_name), meta, copies,
                     None if solution_limit is None else int(solution_limit))


# ---------------------------------------------------------------- the routing model


@dataclass(frozen=True)
class _Model:
    """The routing model of one problem: its layout, OR-Tools objects and end indices."""

    lay: _Layout
    manager: object
    routing: object
    end_indices: list[int]

    def index(self, node: int) -> int:
        """The routing index of layout node ``node``."""
        return self.manager.NodeToIndex(node)

    def decode(self, solution) -> AllocationPlan:
        """The plan of an assignment: each vehicle's tasks and swaps, and its end station."""
        lay, routing = self.lay, self.routing
        routes = []
        for v in range(lay.m):
            index = solution.Value(routing.NextVar(routing.Start(v)))
            stops, end = [], v
            while not routing.IsEnd(index):
                node = self.manager.IndexToNode(index)
                kind = lay.kind[node]
                if kind in (lay.TASK, lay.COPY):
                    stops.append(int(lay.loc[node]))
                elif kind == lay.END_STATION:
                    end = int(lay.loc[node])
                index = solution.Value(routing.NextVar(index))
            if any(s >= lay.m for s in stops):
                routes.append(UavRoute(v, tuple(stops), end))
        return AllocationPlan(tuple(routes))


def _build_model(problem: AllocationProblem, copies: int) -> _Model:
    """The routing model of ``problem`` with ``copies`` recharge copies per station (see
    the module docstring); the parts are added in a fixed order, which the search sees."""
    from ortools.constraint_solver import pywrapcp

    m = problem.n_stations
    lay = _Layout(problem, copies)
    cost, time_m, battery, horizon = _matrices(problem, lay)
    manager = pywrapcp.RoutingIndexManager(lay.size, m, list(range(m)),
                                           [lay.sink(v) for v in range(m)])
    routing = pywrapcp.RoutingModel(manager)
    model = _Model(lay, manager, routing, [routing.End(v) for v in range(m)])
    _add_costs(problem, model, cost, time_m, horizon)
    _add_successor_rules(model)
    if math.isfinite(problem.endurance_s):
        _add_battery(model, battery)
    _add_fleet_rules(problem, model, copies)
    return model


def _add_costs(problem: AllocationProblem, model: _Model, cost: np.ndarray,
               time_m: np.ndarray, horizon: int) -> None:
    """Arc costs (f1 and f2), the "time" dimension and its span cost (f3)."""
    routing = model.routing
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(cost.tolist()))
    routing.AddDimension(routing.RegisterTransitMatrix(time_m.tolist()), 0, horizon, True,
                         "time")
    time_dim = routing.GetDimensionOrDie("time")
    if problem.objective(0.0, 0.0, 1.0, 0.0) > 0:
        time_dim.SetGlobalSpanCostCoefficient(SPAN_COEFFICIENT)


def _add_successor_rules(model: _Model) -> None:
    """Recharge copies optional (zero penalty), and each node's allowed successors (open
    ends: only end-station nodes go to a sink)."""
    lay, routing = model.lay, model.routing
    for node in range(lay.size):
        if lay.kind[node] == lay.COPY:
            routing.AddDisjunction([model.index(node)], 0)
    for node in range(lay.size):
        if lay.kind[node] == lay.SINK:
            continue
        idx = routing.Start(node) if lay.kind[node] == lay.START else model.index(node)
        routing.NextVar(idx).SetValues(
            _allowed_successors(lay, node, model.end_indices, model.index))


def _add_battery(model: _Model, battery: np.ndarray) -> None:
    """The "battery" dimension: full at the start, refilled only at recharge copies."""
    lay, routing = model.lay, model.routing
    solver = routing.solver()
    routing.AddDimension(routing.RegisterTransitMatrix(battery.tolist()), BATTERY_UNITS,
                         BATTERY_UNITS, False, "battery")
    bat = routing.GetDimensionOrDie("battery")
    for v in range(lay.m):
        bat.CumulVar(routing.Start(v)).SetValue(BATTERY_UNITS)
        bat.SlackVar(routing.Start(v)).SetValue(0)
    for node in range(lay.m, lay.size):
        kind = lay.kind[node]
        if kind == lay.COPY:
            idx = model.index(node)
            solver.Add(bat.CumulVar(idx) + bat.SlackVar(idx) <= BATTERY_UNITS)
        elif kind != lay.SINK:
            bat.SlackVar(model.index(node)).SetValue(0)


def _add_fleet_rules(problem: AllocationProblem, model: _Model, copies: int) -> None:
    """Which drones fly: no swap where an idle one is parked, none flies without a task
    (with copies), and ``min_uavs <= flying <= max_uavs``."""
    lay, routing = model.lay, model.routing
    solver = routing.solver()
    m = lay.m
    idle = [model.index(lay.end_station(v)) if lay.open else model.end_indices[v]
            for v in range(m)]
    flies = [solver.IsDifferentCstVar(routing.NextVar(routing.Start(v)), idle[v])
             for v in range(m)]
    for node in range(lay.size):
        if lay.kind[node] == lay.COPY:
            solver.Add(routing.ActiveVar(model.index(node)) <= flies[int(lay.loc[node])])
    if copies:
        count = routing.RegisterUnaryTransitVector(
            [int(k == lay.TASK) for k in lay.kind.tolist()])
        routing.AddDimension(count, 0, problem.n_tasks, True, "tasks")
        tasks_dim = routing.GetDimensionOrDie("tasks")
        for v in range(m):
            solver.Add(tasks_dim.CumulVar(model.end_indices[v]) >= flies[v])
    if problem.min_uavs > 1:
        solver.Add(solver.Sum(flies) >= problem.min_uavs)
    if problem.max_uavs < m:
        solver.Add(solver.Sum(flies) <= problem.max_uavs)


# ---------------------------------------------------------------- the search


@dataclass
class _Best:
    """The best plan found so far, its F, the search status that produced it and how."""

    plan: AllocationPlan | None = None
    value: float = math.inf
    status_code: int | None = None
    how: str = ""


class _Search:
    """Searches on one model: the clock, the search parameters and the solutions seen.

    ``history`` holds ``(seconds, solutions so far, F of the integer costs)`` at each
    improvement and ``found`` counts the solutions over all searches.
    """

    def __init__(self, problem: AllocationProblem, model: _Model, settings: _Settings,
                 t0: float, progress: bool):
        self.problem, self.model, self.settings = problem, model, settings
        self.t0, self.progress = t0, progress
        self.history: list[tuple[float, int, float]] = []
        self.found = 0
        self._callback = self._on_solution  # kept alive while OR-Tools holds it
        model.routing.AddAtSolutionCallback(self._callback)

    def _on_solution(self) -> None:
        self.found += 1
        value = self.model.routing.CostVar().Value() / COST_SCALE
        if not self.history or value < self.history[-1][2] - 1e-12:
            self.history.append((time.perf_counter() - self.t0, self.found, value))
            if self.progress:
                log.info("ortools: solution %d, F ~ %.6f at %.2f s", self.found, value,
                         self.history[-1][0])

    def parameters(self, seconds: float, first_only: bool = False):
        """Search parameters for ``seconds`` (``first_only``: stop at the first solution)."""
        from ortools.constraint_solver import pywrapcp

        sp = pywrapcp.DefaultRoutingSearchParameters()
        sp.first_solution_strategy = self.settings.first
        sp.local_search_metaheuristic = self.settings.meta
        sp.time_limit.FromMilliseconds(max(1, int(seconds * 1000)))
        if first_only:
            sp.solution_limit = 1
        elif self.settings.solution_limit is not None:
            sp.solution_limit = self.settings.solution_limit
        return sp

    def left(self) -> float:
        """Seconds left of the whole solve's limit (negative once past it)."""
        return self.settings.limit_s - (time.perf_counter() - self.t0)

    @staticmethod
    def until(deadline: float) -> float:
        """Seconds to ``deadline`` (a ``perf_counter`` value), at least 0.01."""
        return max(0.01, deadline - time.perf_counter())

    def from_routes(self, routes: list[list[int]] | None):
        """An assignment of the next variables of ``routes`` (layout nodes per vehicle), or
        None when there are none or the model rejects them."""
        # next variables only (SolveFromAssignment completes and checks the rest);
        # ReadAssignmentFromRoutes would restore under the last search's spent limits
        if routes is None:
            return None
        routing = self.model.routing
        assignment = routing.solver().Assignment()
        if not routing.RoutesToAssignment(
                [[self.model.index(node) for node in route] for route in routes], True, True,
                assignment):
            return None
        return assignment

    def improve(self, start, seconds: float):
        """The metaheuristic's best assignment from ``start`` within ``seconds``, or None."""
        return self.model.routing.SolveFromAssignmentWithParameters(
            start, self.parameters(seconds))


def _strategy_start(search: _Search, deadline: float, best: _Best):
    """The first-solution strategy's start, improved until ``deadline``: ``(assignment or
    None, label, the first search's status)``. Should the improvement find nothing, the
    checked first solution itself is offered to ``best``."""
    routing = search.model.routing
    first_try = routing.SolveWithParameters(search.parameters(0.3 * search.until(deadline),
                                                              True))
    first_status = routing.status()
    if first_try is None:
        return None, "", first_status
    label = "first solution by " + search.settings.first_name.upper()
    plan = search.model.decode(first_try)
    solution = search.improve(first_try, search.until(deadline))
    if solution is None:  # keep the checked first solution
        value = evaluate(search.problem, plan).F
        if value < best.value:
            best.plan, best.value, best.status_code, best.how = plan, value, first_status, label
    return solution, label, first_status


def _greedy_start(search: _Search, fleets: list[tuple[int, ...]],
                  tried: set[tuple[int, ...]], deadline: float):
    """Greedy tours on the first fleet of ``fleets`` not ``tried`` whose tours exist,
    improved until ``deadline``: ``(assignment or None, label)``."""
    for fleet in fleets:
        routes = None if fleet in tried else _greedy_routes(search.problem, search.model.lay,
                                                            fleet)
        start = search.from_routes(routes)
        if start is not None:
            tried.add(fleet)
            return search.improve(start, search.until(deadline)), \
                f"greedy start on stations {list(fleet)}"
    return None, ""


def _run_portfolio(search: _Search, starts: list[tuple[str, list]]) -> tuple[_Best, int | None]:
    """Each start of the portfolio in turn, sharing the time left: the best plan by F and
    the status of the first-solution strategy's search (None if it did not run)."""
    routing = search.model.routing
    best, first_status = _Best(), None
    tried: set[tuple[int, ...]] = set()
    for number, (kind, fleets) in enumerate(starts):
        if best.plan is not None and search.left() <= 0.02:
            break
        deadline = time.perf_counter() + search.left() / (len(starts) - number)
        if kind == "strategy":
            solution, label, first_status = _strategy_start(search, deadline, best)
        else:
            solution, label = _greedy_start(search, fleets, tried, deadline)
        if solution is not None:
            plan = search.model.decode(solution)
            value = evaluate(search.problem, plan).F
            if value < best.value - 1e-12:
                best = _Best(plan, value, routing.status(), label)
    return best, first_status


def _last_resort(search: _Search, rng: np.random.Generator) -> _Best:
    """Greedy starts on other fleets, largest first, until one passes the model."""
    problem, routing = search.problem, search.model.routing
    fleets = [f for k in range(problem.max_uavs, problem.min_uavs - 1, -1)
              for f in _candidate_fleets(problem, k, rng, 3)]
    for fleet in fleets:
        start = search.from_routes(_greedy_routes(problem, search.model.lay, fleet))
        solution = None if start is None else search.improve(start, max(0.05, search.left()))
        if solution is not None:
            return _Best(search.model.decode(solution), math.inf, routing.status(),
                         f"greedy start on stations {list(fleet)}")
    return _Best()


def _termination(search: _Search, status_code: int) -> str:
    """The termination of a solve whose best plan came from a search with ``status_code``."""
    from ortools.constraint_solver import routing_enums_pb2

    codes = routing_enums_pb2.RoutingSearchStatus.Value
    limit = search.settings.solution_limit
    if status_code == codes.ROUTING_OPTIMAL:
        return "optimal"
    if limit is not None and search.found >= limit:
        return "iteration_limit"
    if time.perf_counter() - search.t0 >= 0.95 * search.settings.limit_s or status_code in (
            codes.ROUTING_PARTIAL_SUCCESS_LOCAL_OPTIMUM_NOT_REACHED,
            codes.ROUTING_FAIL_TIMEOUT):
        return "time_limit"
    return "converged"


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
    from ortools.constraint_solver import routing_enums_pb2

    t0 = time.perf_counter()
    settings = _settings(problem, config, stop)
    copies = settings.copies

    def result(termination, plan=None, history=(), iterations=0, message=""):
        ev = evaluate(problem, plan) if plan is not None else None
        return upper_result("ortools", plan, ev, termination, time.perf_counter() - t0,
                            iterations, history=history, message=message)

    bad = unservable_tasks(problem)
    if bad:
        return result("infeasible", message=f"task '{problem.task_ids[bad[0]]}' fits no "
                      "sortie from a station to a station")
    search = _Search(problem, _build_model(problem, copies), settings, t0, progress)
    codes = routing_enums_pb2.RoutingSearchStatus.Value
    rng = np.random.default_rng(seed)
    best, first_status = _run_portfolio(search, _starts(problem, rng))
    if best.plan is None and first_status != codes.ROUTING_INFEASIBLE:
        best = _last_resort(search, rng)
    if best.plan is None:
        if first_status == codes.ROUTING_INFEASIBLE:
            return result("infeasible", iterations=search.found, message="OR-Tools proved "
                          f"the model infeasible ({copies} recharge copies per station)")
        return result("error", iterations=search.found, message="no plan found (status "
                      f"{codes.Name(search.model.routing.status())}, {copies} recharge "
                      "copies per station)")
    return result(_termination(search, best.status_code), best.plan, search.history,
                  search.found, f"{codes.Name(best.status_code)}; {best.how}; {copies} "
                  "recharge copies per station")
