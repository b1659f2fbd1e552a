"""Priority planning: the first-come-first-served baseline of air traffic management.

Drones are planned one at a time in a priority order; each keeps the holds it gets, and
every later drone works around all earlier ones (it yields to whoever was there first).
Within a drone, holds are fixed in the order they occur, each at the smallest value
that keeps the drone apart from every drone already planned, given its earlier holds:
every disjunction of :class:`~mctp.models.lower.HoldingProblem` is decided at the hold
of the later-planned drone that its last event depends on, where each of its sides is a
bound ``h <= a`` or ``h >= b`` on that hold (or a constant). The smallest feasible value
is found by jumping from violated lower bounds to the next side that opens. Sortie
endurance rows bound every hold of their sortie from above. A drone that gets stuck (a
hold it needs would break an upper bound) is planned again with a longer wait before
take-off: longer by the amount the stuck hold's need went over its bound (a take-off
wait of ``d`` lowers that need by at most ``d``), and by at least one second (one step in
grid mode). Event times are kept up to date per drone (a hold moves only its own drone's
events), so one hold costs the disjunctions it decides, not a pass over every event.

The order tried first is by decreasing route duration (long routes first, a common
priority rule), then the plan's own order, then increasing duration. Should a drone find
no feasible hold (an upper bound it cannot stay under) in every order, the result says
so with status ``error``; the exact backends have no such failure. The answer is
feasible, never better than the optimum, and has no bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.results import Result, lower_result
from mctp.solvers.stop import StoppingCriterion

#: Feasibility tolerance (s) of each difference constraint.
TOL_S = 1e-9


class _StuckError(Exception):
    """No hold value keeps the current drone apart from the drones planned before it.

    ``need_s`` is how far the hold it needed went over its upper bound (0: unknown).
    """

    def __init__(self, need_s: float = 0.0) -> None:
        super().__init__(need_s)
        self.need_s = need_s


def _owners(problem: HoldingProblem) -> tuple[np.ndarray, np.ndarray]:
    """Per event: the drone whose holds it sums (-1: none) and its last hold index."""
    last_hold = problem.event_last - 1
    has = problem.event_last > problem.event_first
    uav = np.where(has, problem.hold_owner[np.maximum(last_hold, 0), 0], -1)
    return uav, np.where(has, last_hold, -1)


def _plan(problem: HoldingProblem, order: list[int], deadline: float) -> np.ndarray:
    """Holds of priority planning in ``order``; raises :class:`_StuckError` if it gets stuck."""
    n_holds = problem.n_holds
    first, last = problem.event_first, problem.event_last
    uav, step = _owners(problem)
    rank = np.empty(problem.n_uavs, dtype=np.int64)
    rank[np.asarray(order, dtype=np.int64)] = np.arange(len(order))
    ev = problem.disjunctions
    # each disjunction is decided by its latest-planned drone at that drone's last hold
    ranks = np.where(uav[ev] >= 0, rank[np.maximum(uav[ev], 0)], -1)
    decider = ranks.argmax(axis=1)
    rows = np.arange(len(ev))
    decider_uav = uav[ev[rows, decider]]
    mine = uav[ev] == decider_uav[:, None]
    trigger = np.where(mine, step[ev], -1).max(axis=1) if len(ev) else np.zeros(0, int)
    by_hold: dict[int, np.ndarray] = {}
    if len(ev):
        sorted_rows = np.argsort(trigger, kind="stable")
        keys, starts = np.unique(trigger[sorted_rows], return_index=True)
        for key, chunk in zip(keys, np.split(sorted_rows, starts[1:]), strict=True):
            by_hold[int(key)] = chunk
    lin_x, lin_y = problem.linear.T if len(problem.linear) else (np.zeros(0, int),) * 2
    cap = problem.hold_cap_s
    quantum = problem.step_s
    holds = np.zeros(n_holds)
    route_holds = [np.flatnonzero(problem.hold_owner[:, 0] == r) for r in range(problem.n_uavs)]
    route_events = [np.flatnonzero(uav == r) for r in range(problem.n_uavs)]
    e = problem.events(holds)  # kept up to date: a hold moves only its drone's events
    bump = quantum or 1.0
    for r in order:
        delay = 0.0  # the least take-off hold tried; raised when the drone gets stuck
        mine_ev = route_events[r]
        while True:
            try:
                holds[route_holds[r]] = 0.0
                e[mine_ev] = problem.event_const[mine_ev]
                for g in route_holds[r]:
                    if time.perf_counter() > deadline:
                        raise TimeoutError
                    # sortie rows whose landing sums this hold and whose take-off does not
                    live = (first[lin_x] <= g) & (g < last[lin_x]) & ~(
                        (first[lin_y] <= g) & (g < last[lin_y]))
                    upper = float(cap)
                    if live.any():
                        slack = problem.linear_bounds[live] - (e[lin_x[live]] - e[lin_y[live]])
                        upper = min(upper, float(slack.min()))
                    least = delay if g == route_holds[r][0] else 0.0
                    k = by_hold.get(int(g))
                    value = least if k is None else _smallest(problem, k, e, g, upper,
                                                              quantum, least)
                    if value is None:
                        raise _StuckError
                    if value > upper + TOL_S:
                        raise _StuckError(value - upper)
                    holds[g] = value
                    if value:
                        moved = mine_ev[(first[mine_ev] <= g) & (g < last[mine_ev])]
                        e[moved] += value
                break
            except _StuckError as stuck:
                # wait longer on the ground before take-off and plan the drone again
                step = max(bump, stuck.need_s)
                if quantum:
                    step = math.ceil(step / quantum - 1e-9) * quantum
                delay = max(delay + step, holds[route_holds[r][0]])
                holds[route_holds[r]] = 0.0
                e[mine_ev] = problem.event_const[mine_ev]
                if delay > max(problem.horizon_s, 1.0) * 2 or delay > cap:
                    raise
    return holds


def _smallest(problem: HoldingProblem, k: np.ndarray, e: np.ndarray, g: int, upper: float,
              quantum: float, least: float = 0.0) -> float | None:
    """The smallest ``h >= least`` (a multiple of ``quantum`` if set) meeting disjunctions ``k``.

    Past ``upper`` the search stops and returns the value reached (the caller's sign
    that the hold is stuck, and by how much); ``None`` when no side ever opens.

    Side ``s`` of disjunction ``k`` reads ``v + a h <= c`` with ``v`` its value at
    ``h = 0`` and ``a`` in {-1, 0, 1} (whether each event sums hold ``g``).
    """
    first, last = problem.event_first, problem.event_last
    x = problem.disjunctions[k]
    sums = ((first[x] <= g) & (g < last[x])).astype(float)
    a = np.stack([sums[:, 0] - sums[:, 1], sums[:, 2] - sums[:, 3]], axis=1)
    v = np.stack([e[x[:, 0]] - e[x[:, 1]], e[x[:, 2]] - e[x[:, 3]]], axis=1)
    c = problem.bounds[k]
    # a side with a = -1 opens at h >= v - c and stays open
    opens = np.where(a < 0, v - c, np.inf)
    h = math.ceil(least / quantum - 1e-9) * quantum if quantum else least
    while True:
        ok = (v + a * h <= c + TOL_S).any(axis=1)
        if ok.all():
            return h
        nxt = opens[~ok].min(axis=1)
        target = float(nxt.max())
        if not math.isfinite(target):
            return None
        if target > upper + TOL_S:
            return target
        if quantum:
            target = math.ceil(target / quantum - 1e-9) * quantum
        if target <= h:  # rounding landed back; step one quantum on
            target = h + (quantum or TOL_S)
        h = target


def _orders(problem: HoldingProblem) -> list[list[int]]:
    """Priority orders to try: by decreasing duration, the plan's order, increasing."""
    durations = problem.events(np.zeros(problem.n_holds))[problem.end_events] \
        if len(problem.end_events) else np.zeros(problem.n_uavs)
    longest = [int(i) for i in np.argsort(-durations, kind="stable")]
    natural = list(range(problem.n_uavs))
    shortest = longest[::-1]
    out: list[list[int]] = []
    for order in (longest, natural, shortest):
        if order not in out:
            out.append(order)
    return out


@dataclass(frozen=True)
class GreedyConfig:
    """Priority planning has no parameters."""


def solve_one(problem: HoldingProblem, config: GreedyConfig | None = None, *, seed: int = 0,
              stop: StoppingCriterion | None = None) -> Result:
    """Priority planning of the whole of ``problem`` (``seed`` unused: deterministic).

    The registry solves by parts around it
    (:func:`~mctp.solvers.lower.by_parts.solve_by_parts`): drones tied by no conflict do
    not interact, so each independent part is planned on its own, in the same priority
    orders; parts that zero holds solve keep zero holds. ``stop``'s time limit bounds it.
    """
    start = time.perf_counter()
    if problem.n_holds == 0:
        return lower_result("greedy", (), "converged", 0.0, 0.0)
    limit = None if stop is None else stop.time_limit_s
    deadline = start + (limit if limit is not None else math.inf)
    for order in _orders(problem):
        try:
            holds = _plan(problem, order, deadline)
        except _StuckError:
            continue
        except TimeoutError:
            return lower_result("greedy", None, "time_limit", time.perf_counter() - start,
                                message="time limit reached before every drone was planned")
        ok, broken = check_holds(problem, holds, tol=1e-6)
        runtime = time.perf_counter() - start
        if not ok:
            return lower_result("greedy", holds.tolist(), "error", runtime,
                                problem.objective(holds), feasible=False,
                                message=f"{len(broken)} disjunctions broken by the solution")
        return lower_result("greedy", holds.tolist(), "converged", runtime,
                            problem.objective(holds))
    return lower_result("greedy", None, "error", time.perf_counter() - start,
                        message="priority planning got stuck in every order tried (a drone "
                                "could not wait without breaking a conflict or its sortie "
                                "endurance); use an exact backend (highs, cbc, cpsat)")
