"""The upper level as an exact MILP (Pyomo), solved by HiGHS or CBC; for small instances.

Formulation: vehicle-indexed arcs, recharge stops as "via" arcs, MTZ subtour elimination.

*Nodes.* The start ``o_v`` of each drone (station ``v``), the tasks, and an end node
``e_s`` per station.

*Arcs of drone v.* ``(a, b, s)``: from ``a`` (``o_v`` or a task) to ``b`` (a task or an
end node), either direct (``s = -1``) or through a recharge stop at station ``s`` (fly
``a -> s``, swap, fly ``s -> b``). Via arcs exist only with a finite endurance; for each
``(a, b)`` only the stations not dominated in (distance, time, landing leg, fresh leg)
are kept; a swap at the start station before take-off or just before landing at the
same station for good is never useful and left out; arcs that no sortie can contain are
removed.

*Variables.* ``x[v, a, b, s]`` binary; ``y[v]`` drone ``v`` flies; ``u[j]`` the MTZ
position of task ``j``; ``b[j]`` the sortie time when leaving task ``j``; ``Z`` the
makespan.

*Constraints.* ``y[v]`` arcs leave ``o_v``; every task is entered once and, per drone,
left as often as entered; each flying drone enters one end node, and the end node of
station ``s`` is entered iff ``y[s]`` (so the ends are a permutation of the flying
starts; closed: drone ``v`` may only enter ``e_v``); ``x <= y`` for the drone and, on a
via arc, for the drone of the swap station (no swap where an idle drone is parked);
``min_uavs <= sum y <= max_uavs``. Makespan: ``Z >= sum (time of arc) x[v, ...]`` per
drone (flight + work at the task entered + swap on a via arc), exact as arcs are per
drone. Subtours: lifted MTZ (Desrochers-Laporte) on the arcs between tasks aggregated
over drones and stations.
Battery: ``b[j] >= (fresh leg + w_j) x`` over the arcs that enter ``j`` on a fresh
battery (from a start or through a swap), ``b[k] >= b[j] + t_jk + w_k`` under big-M on
the direct arcs, and ``b[j] + (landing leg) x <= endurance`` over the arcs that leave
``j`` for a landing (a swap or the end).

*Objective.* Exactly F: ``c1 sum y + c2 sum d x + c3 Z`` with ``c1, c2, c3`` read off
``problem.objective`` (f4 = 0 here).

*Solve.* HiGHS through Pyomo's appsi interface (the solver behind
``SolverFactory("appsi_highs")``), one thread, MIP gap 1e-7, started from greedy closed
tours (the least busy drone takes its nearest task, with a swap where needed); CBC
through ``SolverFactory("cbc")`` on request. ``bound`` is the solver's lower bound on F.
The time limit covers the whole call: listing the arcs, building the Pyomo model (both
checked against the deadline as they go; a model too large to build or translate in the
time left is not started) and translating it for HiGHS; the solver gets what remains.
When time runs out first the status is ``timeout`` and the plan is the greedy start.

Limits: at most one recharge stop between two consecutive tasks (and between the start
and the first task, and the last task and the end): chains of swaps from station to
station are not modelled, so "optimal" and "infeasible" hold for plans under that rule
(params ``max_recharges`` further caps the swaps per drone). The model has about
``m n (n + m)`` binaries and its LP bound is weak on the makespan: meant for up to about
8-10 tasks and a few stations.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import subprocess
import time
from dataclasses import dataclass

from mctp.errors import InputError
from mctp.models.upper import (
    AllocationPlan,
    AllocationProblem,
    UavRoute,
    evaluate,
    unservable_tasks,
)
from mctp.solvers.pyomo_support import cbc_executable, pyomo_termination
from mctp.solvers.results import Result, upper_result
from mctp.solvers.stop import StoppingCriterion

log = logging.getLogger(__name__)

#: The time limit without one (the registry lists it as milp's default).
DEFAULT_LIMIT_S = 60.0


@dataclass(frozen=True)
class MilpUpperConfig:
    """The upper MILP's parameters (``--param KEY=VALUE``).

    ``solver``: ``highs`` (Pyomo appsi) or ``cbc`` (on PATH or PuLP's bundled binary);
    ``max_recharges``: recharge stops allowed per drone (``None``: no limit);
    ``mip_gap``: the relative MIP gap.
    """

    solver: str = "highs"
    max_recharges: int | None = None
    mip_gap: float = 1e-7

    def __post_init__(self) -> None:
        if self.solver not in ("highs", "cbc"):
            raise InputError(f"milp: parameter 'solver' must be 'highs' or 'cbc', got "
                             f"'{self.solver}'")
        if self.max_recharges is not None and self.max_recharges < 0:
            raise InputError(f"milp: parameter 'max_recharges' must be >= 0, got "
                             f"{self.max_recharges}")


class _OutOfTimeError(Exception):
    """The time limit ran out while the model was being built."""


def _check(deadline: float) -> None:
    if time.perf_counter() > deadline:
        raise _OutOfTimeError


class _Graph:
    """Nodes, per-drone arcs and their data (distance, time, landing and fresh legs)."""

    def __init__(self, problem: AllocationProblem, deadline: float = math.inf):
        m, n = problem.n_stations, problem.n_tasks
        t, d, w = problem.time_s, problem.distance_m, problem.work_s
        E, swap = problem.endurance_s, problem.swap_s
        self.m, self.n = m, n
        self.tasks = list(range(m, m + n))
        self.ends = [m + n + s for s in range(m)]
        tol = 1e-9 * max(1.0, E if math.isfinite(E) else 1.0)
        into = {j: t[:m, j].min() for j in self.tasks}  # cheapest take-off into j
        out = {j: t[j, :m].min() for j in self.tasks}  # cheapest landing from j

        def place(i: int) -> int:
            return i if i < m + n else i - m - n

        def opens(s: int, b: int) -> bool:  # a fresh sortie from station s to b fits
            if b < m + n:
                return t[s, b] + w[b - m] + out[b] <= E + tol
            return t[s, place(b)] <= E + tol

        def continues(a: int, b: int) -> bool:  # task a then b in one sortie fits
            head = into[a] + w[a - m]
            if b < m + n:
                return head + t[a, b] + w[b - m] + out[b] <= E + tol
            return head + t[a, place(b)] <= E + tol

        def lands(a: int, s: int, v: int) -> bool:  # leaving a, landing at s fits
            return (t[v, s] if a < m else into[a] + w[a - m] + t[a, s]) <= E + tol

        self.place = place
        self.arcs: list[tuple[int, int, int, int]] = []
        self.dist: dict[tuple, float] = {}
        self.time: dict[tuple, float] = {}
        self.landing: dict[tuple, float] = {}  # flight leg into a landing (swap or end)
        self.fresh: dict[tuple, float] = {}  # sortie time on reaching task b, fresh battery
        kept: dict[tuple[int, int], list] = {}  # (a, b) -> undominated via options, a a task
        for v in range(m):
            ends = [self.ends[v]] if problem.closed else self.ends
            for a in [v, *self.tasks]:
                _check(deadline)
                for b in self.tasks + ends:
                    if a == b or (a < m and b in self.ends):
                        continue
                    la, lb = place(a), place(b)
                    work = w[b - m] if b < m + n else 0.0
                    if opens(v, b) if a < m else continues(a, b):
                        key = (v, a, b, -1)
                        self._add(key, d[la, lb], t[la, lb] + work,
                                  t[la, lb] if b in self.ends else None,
                                  t[la, lb] + work if a < m and b < m + n else None)
                    if not math.isfinite(E):
                        continue
                    # a task's via options do not depend on the drone: computed once
                    best = kept.get((a, b)) if a >= m else None
                    if best is None:
                        options = []
                        for s in range(m):
                            if (a < m and s == v) or (b in self.ends and s == lb):
                                continue
                            if lands(a, s, v) and opens(s, b):
                                options.append((d[la, s] + d[s, lb], t[la, s] + swap + t[s, lb],
                                                t[la, s], t[s, lb], s))
                        best = [o for o in options if not any(
                            p[:4] != o[:4] and all(p[i] <= o[i] for i in range(4))
                            or (p[:4] == o[:4] and p[4] < o[4]) for p in options)]
                        if a >= m:
                            kept[(a, b)] = best
                    for o in best:
                        key = (v, a, b, o[4])
                        self._add(key, o[0], o[1] + work, t[la, o[4]],
                                  t[o[4], lb] + work if b < m + n else None)

    def _add(self, key, dist, time_s, landing, fresh) -> None:
        self.arcs.append(key)
        self.dist[key] = float(dist)
        self.time[key] = float(time_s)
        if landing is not None:
            self.landing[key] = float(landing)
        if fresh is not None:
            self.fresh[key] = float(fresh)


@dataclass(frozen=True)
class _ArcIndex:
    """The model's arc variables by ``(drone, node entered)``, ``(drone, node left)``, and
    the arc keys by ``(from, to)`` over all drones and stations."""

    into: dict[tuple[int, int], list]
    out: dict[tuple[int, int], list]
    pair: dict[tuple[int, int], list]


def _arc_index(g: _Graph, x) -> _ArcIndex:
    into: dict[tuple[int, int], list] = {}
    out: dict[tuple[int, int], list] = {}
    pair: dict[tuple[int, int], list] = {}
    for key in g.arcs:
        v, a, b, _ = key
        into.setdefault((v, b), []).append(x[key])
        out.setdefault((v, a), []).append(x[key])
        pair.setdefault((a, b), []).append(key)
    return _ArcIndex(into, out, pair)


def _total(terms) -> object:
    return sum(terms) if terms else 0.0


def _add_routing_rules(problem: AllocationProblem, g: _Graph, model, arcs: _ArcIndex,
                       max_recharges: int | None, deadline: float):
    """Flow, ends, makespan, swaps and fleet bounds (see the module docstring); returns
    the number of drones that fly, as an expression."""
    m = problem.n_stations
    x, y, cons = model.x, model.y, model.cons
    into, out = arcs.into, arcs.out
    for v in range(m):
        _check(deadline)
        cons.add(_total(out.get((v, v))) == y[v])
        for j in g.tasks:
            if into.get((v, j)) or out.get((v, j)):
                cons.add(_total(into.get((v, j))) == _total(out.get((v, j))))
        cons.add(sum(_total(into.get((v, e))) for e in g.ends) == y[v])
        mine = [key for key in g.arcs if key[0] == v]
        cons.add(sum(g.time[key] * x[key] for key in mine) <= model.Z)
        if max_recharges is not None:
            swaps = [x[key] for key in mine if key[3] >= 0]
            if swaps:
                cons.add(sum(swaps) <= max_recharges)
    for key in g.arcs:
        _check(deadline)
        cons.add(x[key] <= y[key[0]])
        if key[3] >= 0 and key[3] != key[0]:  # no swap where an idle drone is parked
            cons.add(x[key] <= y[key[3]])
    for j in g.tasks:
        cons.add(sum(_total(into.get((v, j))) for v in range(m)) == 1)
    for s in range(m):
        cons.add(sum(_total(into.get((v, g.ends[s]))) for v in range(m)) == y[s])
    flying = sum(y[v] for v in range(m))
    if problem.min_uavs > 1:
        cons.add(flying >= problem.min_uavs)
    if problem.max_uavs < m:
        cons.add(flying <= problem.max_uavs)
    return flying


def _add_subtour_rules(problem: AllocationProblem, g: _Graph, model, pair: dict,
                       deadline: float) -> None:
    """Lifted MTZ on task-to-task arcs aggregated over drones and stations."""
    import pyomo.environ as pyo

    m, n = problem.n_stations, problem.n_tasks
    x = model.x
    model.u = pyo.Var(g.tasks, bounds=(1, n))
    for (a, b), keys in pair.items():
        if a < m or b >= m + n:
            continue
        _check(deadline)
        back = sum(x[k] for k in pair.get((b, a), [])) if n > 2 else 0
        model.cons.add(model.u[b] >= model.u[a] + 1 - n * (1 - sum(x[k] for k in keys))
                       + (n - 2) * back)


def _add_battery_rules(problem: AllocationProblem, g: _Graph, model, pair: dict,
                       deadline: float) -> None:
    """The sortie time when leaving each task, within the endurance."""
    import pyomo.environ as pyo

    m, n = problem.n_stations, problem.n_tasks
    t, w, E = problem.time_s, problem.work_s, problem.endurance_s
    x, cons = model.x, model.cons
    low = {j: min(float(t[:m, j].min() + w[j - m]), E) for j in g.tasks}
    model.b = pyo.Var(g.tasks, bounds=lambda _, j: (low[j], E))
    fresh: dict[int, list] = {}
    landing: dict[int, list] = {}
    for key in g.arcs:
        _check(deadline)
        if key in g.fresh:
            fresh.setdefault(key[2], []).append(g.fresh[key] * x[key])
        if key in g.landing and key[1] >= m:
            landing.setdefault(key[1], []).append(g.landing[key] * x[key])
    for j in g.tasks:
        if fresh.get(j):
            cons.add(sum(fresh[j]) <= model.b[j])
        if landing.get(j):
            cons.add(model.b[j] + sum(landing[j]) <= E)
    for (a, b), keys in pair.items():
        direct = [x[k] for k in keys if k[3] < 0]
        if a < m or b >= m + n or not direct:
            continue
        _check(deadline)
        big = E + t[a, b]
        cons.add(model.b[b] >= model.b[a] + t[a, b] + w[b - m] - big * (1 - sum(direct)))


def _build(problem: AllocationProblem, g: _Graph, max_recharges: int | None,
           deadline: float = math.inf):
    """The Pyomo model; raises :class:`_OutOfTimeError` once past ``deadline``.

    Its parts are added in a fixed order (variables, routing rules, subtours, battery,
    objective), which the solver sees.
    """
    import pyomo.environ as pyo

    model = pyo.ConcreteModel()
    model.x = pyo.Var(g.arcs, domain=pyo.Binary)
    model.y = pyo.Var(range(problem.n_stations), domain=pyo.Binary)
    model.Z = pyo.Var(bounds=(0.0, None))
    model.cons = pyo.ConstraintList()
    arcs = _arc_index(g, model.x)
    flying = _add_routing_rules(problem, g, model, arcs, max_recharges, deadline)
    _add_subtour_rules(problem, g, model, arcs.pair, deadline)
    if math.isfinite(problem.endurance_s):
        _add_battery_rules(problem, g, model, arcs.pair, deadline)
    _check(deadline)
    c1 = problem.objective(1.0, 0.0, 0.0, 0.0)
    c2 = problem.objective(0.0, 1.0, 0.0, 0.0)
    c3 = problem.objective(0.0, 0.0, 1.0, 0.0)
    distance = sum(g.dist[key] * model.x[key] for key in g.arcs)
    model.obj = pyo.Objective(expr=c1 * flying + c2 * distance + c3 * model.Z,
                              sense=pyo.minimize)
    return model


def _greedy_tours(problem: AllocationProblem, g: _Graph, by_pair: dict,
                  fleet: list[int]) -> dict | None:
    """Closed tours of ``fleet`` on the model's arcs, or None; see :func:`_greedy_start`."""
    m, n = problem.n_stations, problem.n_tasks
    t, w, E = problem.time_s, problem.work_s, problem.endurance_s
    land = {j: float(t[j, fleet].min()) for j in g.tasks}
    state = {v: [v, 0.0, 0.0, []] for v in fleet}  # node, sortie, busy, arcs
    sorties: dict[int, float] = {}

    def step(v: int, b: int) -> bool:
        a, sortie, busy, keys = state[v]
        la, lb = g.place(a), g.place(b)
        work = w[b - m] if b < m + n else 0.0
        tail = work + land[b] if b < m + n else 0.0
        best = None
        for key in by_pair.get((v, a, b), []):
            s = key[3]
            if s < 0:
                ok, after = sortie + t[la, lb] + tail <= E, sortie + t[la, lb] + work
            elif s in fleet:
                ok, after = sortie + t[la, s] <= E and t[s, lb] + tail <= E, t[s, lb] + work
            else:
                continue
            if ok and (best is None or g.time[key] < g.time[best[0]]):
                best = (key, after)
        if best is None:
            return False
        keys.append(best[0])
        state[v] = [b, best[1], busy + g.time[best[0]], keys]
        if b < m + n:
            sorties[b] = best[1]
        return True

    left = set(g.tasks)
    while left:
        v = min(fleet, key=lambda u: state[u][2] if state[u][3] else -1.0)
        here = g.place(state[v][0])
        for j in sorted(left, key=lambda j: t[here, j]):
            if step(v, j):
                left.discard(j)
                break
        else:
            return None
    if any(not state[v][3] for v in fleet) or not all(step(v, g.ends[v]) for v in fleet):
        return None
    values = {"x": dict.fromkeys(g.arcs, 0.0), "y": {v: float(v in fleet) for v in range(m)},
              "Z": max(state[v][2] for v in fleet), "u": {}, "b": sorties}
    for v in fleet:
        for pos, key in enumerate(state[v][3]):
            values["x"][key] = 1.0
            if key[2] < m + n:
                values["u"][key[2]] = float(pos + 1)
    return values


def _greedy_start(problem: AllocationProblem, g: _Graph,
                  max_recharges: int | None = None) -> dict | None:
    """A feasible MIP start: closed tours, the least busy drone takes its nearest task.

    Uses only the model's arcs (so one swap per gap, at the fleet's stations) and tries
    fleets of the stations nearest the tasks, largest first. Returns variable values,
    or None when no fleet works or the first that works swaps more than
    ``max_recharges`` times on some drone.
    """
    import numpy as np

    m = problem.n_stations
    by_pair: dict[tuple[int, int, int], list] = {}
    for key in g.arcs:
        by_pair.setdefault(key[:3], []).append(key)
    order = [int(v) for v in np.argsort(problem.distance_m[:m, m:].sum(axis=1))]
    for k in range(min(problem.max_uavs, problem.n_tasks), problem.min_uavs - 1, -1):
        values = _greedy_tours(problem, g, by_pair, sorted(order[:k]))
        if values is not None:
            return None if _over_cap(values, m, max_recharges) else values
    return None


def _over_cap(values: dict, m: int, max_recharges: int | None) -> bool:
    """Whether a MIP start swaps more than ``max_recharges`` times on some drone."""
    return max_recharges is not None and any(
        sum(1 for key, on in values["x"].items() if on and key[0] == v and key[3] >= 0)
        > max_recharges for v in range(m))


def _routes(problem: AllocationProblem, g: _Graph, arcs, flying) -> AllocationPlan:
    """The plan of the chosen ``arcs`` for the drones in ``flying``."""
    m, n = problem.n_stations, problem.n_tasks
    succ: dict[int, dict[int, tuple]] = {}
    for key in arcs:
        succ.setdefault(key[0], {})[key[1]] = key
    routes = []
    for v in sorted(flying):
        node, stops, end = v, [], v
        for _ in range(n + 1):
            key = succ.get(v, {}).get(node)
            if key is None:
                break
            _, _, b, s = key
            if s >= 0:
                stops.append(s)
            if b >= m + n:
                end = g.place(b)
                break
            stops.append(b)
            node = b
        routes.append(UavRoute(v, tuple(stops), end))
    return AllocationPlan(tuple(routes))


def _decode(problem: AllocationProblem, g: _Graph, model) -> AllocationPlan:
    flying = [v for v in range(problem.n_stations) if (model.y[v].value or 0.0) > 0.5]
    arcs = [key for key in g.arcs if (model.x[key].value or 0.0) > 0.5]
    return _routes(problem, g, arcs, flying)


def _start_plan(problem: AllocationProblem, g: _Graph, start: dict | None):
    """The greedy MIP start as a plan (None without one)."""
    if start is None:
        return None
    return _routes(problem, g, [key for key, on in start["x"].items() if on > 0.5],
                   [v for v, on in start["y"].items() if on > 0.5])


#: A low estimate of the seconds of model building per arc.
BUILD_S_PER_ARC = 2e-5
#: Seconds of Pyomo-to-solver translation per second of model building (a high estimate).
TRANSLATE_PER_BUILD_S = 3.0
#: Seconds kept back from the solver's own limit for loading and decoding its answer.
RESERVE_S = 0.2


@dataclass(frozen=True)
class _Reply:
    """Makes a solve's :class:`Result`: the problem, the clock's start and the solver."""

    problem: AllocationProblem
    t0: float
    backend: str

    def result(self, termination: str, plan=None, bound=None, nodes: int = 0,
               message: str = "") -> Result:
        """``plan`` re-scored by :func:`~mctp.models.upper.evaluate`, with a one-row
        history, and ``message`` after the solver's name."""
        ev = evaluate(self.problem, plan) if plan is not None else None
        elapsed = time.perf_counter() - self.t0
        history = ((elapsed, nodes, ev.F),) if ev is not None else ()
        if ev is not None and not ev.feasible:
            message += f"; evaluate rejects the plan: {ev.violations[0]}"
        return upper_result("milp", plan, ev, termination, elapsed, nodes, bound, history,
                            f"{self.backend}: {message}")

    def out_of_time(self, stage: str, fallback) -> Result:
        """The time limit reached at ``stage``: the greedy start plan ``fallback``, if any."""
        what = "the greedy start plan" if fallback is not None else "no plan"
        return self.result("time_limit", fallback, message=f"time limit reached {stage}; {what}")


@dataclass(frozen=True)
class _SolverRun:
    """What the MIP solver answered: its termination condition, whether a plan is loaded
    into the model, its bound on F, its node count and its word on the outcome."""

    condition: object
    has_plan: bool
    bound: object
    nodes: int
    message: str


def _timed_build(problem: AllocationProblem, g: _Graph, cap: int | None,
                 deadline: float) -> tuple[object, float]:
    """The Pyomo model and the seconds it took; raises :class:`_OutOfTimeError` naming the
    stage when the model cannot be built, or then translated, before ``deadline``."""
    # creating the variables cannot be interrupted: skip a model that cannot even be built
    if time.perf_counter() + BUILD_S_PER_ARC * len(g.arcs) > deadline:
        raise _OutOfTimeError("before building the model (too many arcs for the time left)")
    t_build = time.perf_counter()
    try:
        model = _build(problem, g, cap, deadline)
    except _OutOfTimeError:
        raise _OutOfTimeError("while building the model") from None
    build_s = time.perf_counter() - t_build
    # translating the model for the solver takes a few times as long as building it, and
    # no solver limit covers it: give up now if it would not leave the solver any time
    if time.perf_counter() + TRANSLATE_PER_BUILD_S * build_s + RESERVE_S > deadline:
        raise _OutOfTimeError("before the solver could start (the model is too large for it)")
    return model, build_s


def _set_start(model, start: dict) -> None:
    """The greedy MIP start's values on the model's variables."""
    for key, value in start["x"].items():
        model.x[key].value = value
    for v, value in start["y"].items():
        model.y[v].value = value
    model.Z.value = start["Z"]
    for j, value in start["u"].items():
        model.u[j].value = value
    if hasattr(model, "b"):
        for j, value in start["b"].items():
            model.b[j].value = value


def _run_highs(model, warm: bool, deadline: float, gap: float, seed: int,
               progress: bool) -> _SolverRun:
    """HiGHS through Pyomo's appsi; raises :class:`_OutOfTimeError` when translating the
    model left it no time."""
    from pyomo.contrib.appsi.solvers import Highs

    opt = Highs()  # the solver behind SolverFactory("appsi_highs")
    opt.set_instance(model)  # the translation, timed here rather than in solve()
    for flag in ("check_for_new_or_removed_constraints", "check_for_new_or_removed_vars",
                 "check_for_new_or_removed_params", "check_for_new_objective",
                 "update_constraints", "update_vars", "update_params",
                 "update_named_expressions", "update_objective"):
        setattr(opt.update_config, flag, False)  # the model does not change
    remaining = deadline - time.perf_counter() - RESERVE_S
    if remaining <= 0:
        raise _OutOfTimeError("while translating the model for HiGHS")
    opt.config.time_limit = remaining
    opt.config.load_solution = False
    opt.config.stream_solver = progress
    opt.config.warmstart = warm
    # no "threads" option: HiGHS refuses to change it once any HiGHS instance in the
    # process has started its scheduler (the lower level's may have), and answers
    # "unknown"
    opt.highs_options = {"mip_rel_gap": gap, "mip_abs_gap": 1e-9,
                         "mip_feasibility_tolerance": 1e-9, "random_seed": int(seed)}
    res = opt.solve(model)
    cond = res.termination_condition
    try:
        nodes = int(opt._solver_model.getInfo().mip_node_count)
    except Exception:  # noqa: BLE001 - statistics only
        nodes = 0
    has_plan = res.best_feasible_objective is not None
    if has_plan:
        res.solution_loader.load_vars()
    return _SolverRun(cond, has_plan, res.best_objective_bound, nodes, str(cond.name))


def _run_cbc(model, warm: bool, deadline: float, build_s: float, gap: float, seed: int,
             progress: bool) -> _SolverRun:
    """CBC through ``SolverFactory("cbc")``; raises :class:`_OutOfTimeError` when writing
    the model would leave it no time, or when CBC overran its own limit."""
    import pyomo.environ as pyo

    exe = cbc_executable()
    if exe is None:
        raise InputError("milp: CBC is not available; put cbc on PATH or "
                         "pip install pulp, or use params={'solver': 'highs'}")
    # the LP file is written inside solve(), before CBC's clock starts
    remaining = deadline - time.perf_counter() - TRANSLATE_PER_BUILD_S * build_s - RESERVE_S
    if remaining <= 0:
        raise _OutOfTimeError("before CBC could start")
    opt = pyo.SolverFactory("cbc", executable=exe)
    opt.options["ratioGap"] = gap
    opt.options["randomCbcSeed"] = int(seed) + 1
    from pyomo.common.errors import ApplicationError

    try:
        res = opt.solve(model, timelimit=remaining, load_solutions=False, tee=progress,
                        warmstart=warm)
    except subprocess.TimeoutExpired:  # Pyomo kills CBC a second past its own limit
        raise _OutOfTimeError("while CBC ran (it did not stop at its own limit)") from None
    except ApplicationError as error:
        # CBC can crash (a segmentation fault) on a MIP start cut short by its time
        # limit: run it once more without the start in the time left, else give up
        if warm:
            return _run_cbc(model, False, deadline, build_s, gap, seed, progress)
        return _SolverRun(pyo.TerminationCondition.error, False, None, 0,
                          f"CBC exited abnormally ({error})")
    cond = res.solver.termination_condition
    has_plan = len(res.solution) > 0 and pyomo_termination(cond) != "infeasible"
    if has_plan:
        model.solutions.load_from(res)
        has_plan = all(v.value is not None for v in model.y.values())
    return _SolverRun(cond, has_plan, res.problem.lower_bound, 0, str(cond))


def _answer(reply: _Reply, g: _Graph, model, run: _SolverRun, fallback) -> Result:
    """The result of a solver's run: its plan, else the greedy start on a time-out."""
    bound = run.bound
    bound = float(bound) if bound is not None and math.isfinite(float(bound)) else None
    termination = pyomo_termination(run.condition)
    nodes, message = run.nodes, run.message
    if run.has_plan:
        plan = _decode(reply.problem, g, model)
        return reply.result(termination, plan, bound, nodes, message)
    if termination == "infeasible":
        return reply.result("infeasible", nodes=nodes, message=f"{message} (one swap per gap)")
    if termination == "time_limit" and fallback is not None:
        return reply.result("time_limit", fallback, bound, nodes,
                            f"{message}; no better plan than the greedy start")
    return reply.result("error", bound=bound, nodes=nodes, message=f"{message}; no plan found")


def solve(problem: AllocationProblem, config: MilpUpperConfig | None = None, *,
          seed: int = 0, stop: StoppingCriterion | None = None, progress: bool = False
          ) -> Result:
    """Solve the upper level exactly (under the one-swap-per-gap rule) as a MILP.

    Parameters
    ----------
    problem
        The upper level; meant for up to about 10 tasks.
    config
        See :class:`MilpUpperConfig`.
    seed
        The MIP solver's random seed.
    stop
        Its time limit is the wall-clock limit of the whole call (default 60 s):
        building the arcs and the Pyomo model and translating it for the solver count
        too. When the limit runs out before the solver has a plan, the termination is
        ``time_limit`` with the greedy MIP start as the plan (no plan if even the arcs
        were not built in time).
    progress
        Stream the solver's log (through logging for HiGHS, to stdout for CBC).

    Returns
    -------
    Result
        The plan re-scored by :func:`mctp.models.upper.evaluate`, with the solver's lower
        bound on F as ``bound`` (``iterations`` is HiGHS's branch-and-bound node count).
    """
    # Pyomo is imported before the clock starts: its first import is not model building
    import pyomo.environ  # noqa: F401

    t0 = time.perf_counter()
    params = dataclasses.asdict(config or MilpUpperConfig())
    limit = None if stop is None else stop.time_limit_s
    limit = DEFAULT_LIMIT_S if limit is None else float(limit)
    backend = params.get("solver", "highs")
    cap = params.get("max_recharges")
    cap = None if cap is None else int(cap)
    gap = float(params.get("mip_gap", 1e-7))
    reply = _Reply(problem, t0, backend)
    bad = unservable_tasks(problem)
    if bad:
        return reply.result("infeasible", message=f"task '{problem.task_ids[bad[0]]}' fits "
                            "no sortie from a station to a station")
    deadline = t0 + limit
    try:
        g = _Graph(problem, deadline)
    except _OutOfTimeError:
        return reply.result("time_limit", message="time limit reached while listing the "
                            "arcs; no plan")
    start = _greedy_start(problem, g, cap)
    fallback = _start_plan(problem, g, start)
    try:
        model, build_s = _timed_build(problem, g, cap, deadline)
        if start is not None:
            _set_start(model, start)
        if backend == "highs":
            run = _run_highs(model, start is not None, deadline, gap, seed, progress)
        else:
            run = _run_cbc(model, start is not None, deadline, build_s, gap, seed, progress)
    except _OutOfTimeError as stopped:
        return reply.out_of_time(str(stopped), fallback)
    return _answer(reply, g, model, run, fallback)
