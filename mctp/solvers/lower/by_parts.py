"""The holding problem solved by parts: any lower backend's ``solve_one``, wrapped.

Drones that no conflict ties together do not interact, so the holding problem splits
into independent parts (:func:`split_components`); with the total hold as objective the
optimum is the sum of the parts' optima. :func:`solve_by_parts` solves a problem with any
backend's ``solve_one(part, config, seed=, stop=)`` (the one-model solve of a whole
problem, :class:`~mctp.solvers.registry.Backend`'s ``function``): exact backends by row
generation from the conflicts that zero holds leave, the others part by part. The
registry wraps every lower backend in it, so no backend has to remember to.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mctp.models.lower import HoldingProblem, check_holds, rows_hold
from mctp.solvers.lower import greedy
from mctp.solvers.lower.fixed_sides import least_holds, repair_holds
from mctp.solvers.results import Result, lower_result
from mctp.solvers.stop import WorkLimit, time_limit

#: Priority planning's own budget (s) when an exact backend runs out of time without
#: holds that keep every row: at least this long (or a quarter of the time limit, if
#: more), counted from when the fallback starts, not from the spent limit. A solve can
#: therefore end up to this much past its time limit; priority planning itself is fast
#: (``benchmarks/lower_fallback.py`` measures it).
FALLBACK_MIN_S = 5.0
#: Share of the time limit priority planning's fallback gets when that is more.
FALLBACK_SHARE = 0.25
#: Share of the time limit the first incumbent (priority planning, polished) may take.
INCUMBENT_SHARE = 0.2
#: Time (s) the repair of one round's holds into an incumbent may take, and at most this
#: share of the time limit (a 2 s solve in the bilevel loop gives it 0.1 s).
REPAIR_S = 1.0
REPAIR_SHARE = 0.05
#: Row generation adds, with the disjunctions a round's holds break, those they keep by
#: less than this margin (s) on either side: the rows kept only just are those the next
#: round's holds would likely break, so dense parts take fewer rounds.
NEAR_S = 40.0


def _row_anchors(problem: HoldingProblem) -> tuple[np.ndarray, np.ndarray]:
    """Per disjunction and per linear row, one hold its events sum (-1: none)."""
    rep = np.where(problem.event_last > problem.event_first, problem.event_first, -1)
    out = []
    for rows in (problem.disjunctions, problem.linear):
        out.append(rep[rows].max(axis=1) if len(rows) else np.zeros(0, dtype=np.int64))
    return out[0], out[1]


def _hold_labels(problem: HoldingProblem, rows: np.ndarray) -> np.ndarray:
    """Connected parts of the holds: linked by one event's run, by one of the
    disjunctions ``rows`` or by one linear row."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    n_holds = problem.n_holds
    first, last = problem.event_first, problem.event_last
    rep = np.where(last > first, first, -1)
    long = last - first >= 2  # the holds of one event's run are chained: i ~ i + 1
    cover = np.zeros(n_holds + 1, dtype=np.int64)
    np.add.at(cover, first[long], 1)
    np.add.at(cover, last[long] - 1, -1)
    chain = np.flatnonzero(np.cumsum(cover)[:-1] > 0)
    src, dst = [chain], [chain + 1]
    for events in (problem.disjunctions[rows], problem.linear):
        if not len(events):
            continue
        r = rep[events]
        anchor = r.max(axis=1)
        for col in range(r.shape[1]):
            use = r[:, col] >= 0
            src.append(anchor[use])
            dst.append(r[use, col])
    src_a, dst_a = np.concatenate(src), np.concatenate(dst)
    graph = sp.coo_matrix((np.ones(len(src_a)), (src_a, dst_a)), shape=(n_holds, n_holds))
    return connected_components(graph, directed=False)[1]


def _part(problem: HoldingProblem, holds: np.ndarray, rows: np.ndarray,
          linear_rows: np.ndarray) -> HoldingProblem:
    """The problem restricted to ``holds`` (sorted), disjunctions ``rows`` and linear rows
    ``linear_rows`` (whose holds are all in ``holds``): drones and events renumbered."""
    first, last = problem.event_first, problem.event_last
    has = last > first
    new_hold = np.full(problem.n_holds, -1, dtype=np.int64)
    new_hold[holds] = np.arange(len(holds))
    inside = np.zeros(problem.n_holds, dtype=bool)
    inside[holds] = True
    events = np.flatnonzero(~has | inside[np.where(has, first, 0)])
    new_event = np.full(len(first), -1, dtype=np.int64)
    new_event[events] = np.arange(len(events))
    sub_has = has[events]
    sub_first = np.where(sub_has, new_hold[first[events]], 0)
    sub_last = np.where(sub_has, new_hold[np.maximum(last[events] - 1, 0)] + 1, 0)
    owner = problem.hold_owner[holds]
    uavs, owner_uav = np.unique(owner[:, 0], return_inverse=True)
    ends = problem.end_events
    ends = ends[has[ends] & inside[np.where(has[ends], first[ends], 0)]] if len(ends) else ends
    return HoldingProblem(
        uav_ids=tuple(problem.uav_ids[u] for u in uavs.tolist()),
        hold_owner=np.column_stack([owner_uav.reshape(-1), owner[:, 1]]),
        event_const=problem.event_const[events], event_first=sub_first,
        event_last=sub_last, disjunctions=new_event[problem.disjunctions[rows]],
        bounds=problem.bounds[rows], kinds=tuple(problem.kinds[i] for i in rows.tolist()),
        labels=tuple(problem.labels[i] for i in rows.tolist()),
        hold_cap_s=problem.hold_cap_s, horizon_s=problem.horizon_s, mode=problem.mode,
        dt_s=problem.dt_s, linear=new_event[problem.linear[linear_rows]].reshape(-1, 2),
        linear_bounds=problem.linear_bounds[linear_rows], end_events=new_event[ends],
        hold_offset_s=problem.hold_offset_s[holds])


def _parts(problem: HoldingProblem, active: np.ndarray, need: np.ndarray
           ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(holds, disjunctions, linear rows)`` of each connected part under the active
    disjunctions ``active`` (bool mask) that holds one of the rows ``need`` (bool over
    disjunctions then linear rows)."""
    rows = np.flatnonzero(active)
    label = _hold_labels(problem, rows)
    anchor_d, anchor_l = _row_anchors(problem)
    row_label = np.where(anchor_d >= 0, label[np.maximum(anchor_d, 0)], -1)
    lin_label = np.where(anchor_l >= 0, label[np.maximum(anchor_l, 0)], -1)
    n_d = problem.n_disjunctions
    wanted = np.unique(np.r_[row_label[need[:n_d]], lin_label[need[n_d:]]])
    order = np.argsort(label, kind="stable")
    starts = np.searchsorted(label[order], wanted)
    stops = np.searchsorted(label[order], wanted, side="right")
    out = []
    for part, lo, hi in zip(wanted.tolist(), starts.tolist(), stops.tolist(), strict=True):
        if part < 0:
            continue
        out.append((np.sort(order[lo:hi]), rows[row_label[rows] == part],
                    np.flatnonzero(lin_label == part)))
    return out


def split_components(problem: HoldingProblem
                     ) -> list[tuple[HoldingProblem, np.ndarray]] | None:
    """The independent parts of ``problem`` that zero holds do not already solve.

    Holds are linked when one event sums them both or one row (a disjunction or a
    linear row) involves them both; the connected parts (in practice: groups of drones
    tied by conflicts) share no constraint, so with the total hold as objective the
    optimum is the sum of the parts' optima. A part whose every row zero holds satisfy
    has zero as its optimum and is left out. Each part comes as a
    :class:`HoldingProblem` of its own (drones renumbered in order, events renumbered,
    the same cap, horizon, mode and step) with the indices of its holds in
    ``problem``'s. ``None`` when the problem cannot be split this way: a makespan weight
    ties every drone together, or a row with no hold in it is broken at zero.
    """
    if problem.n_holds == 0 or problem.makespan_weight:
        return None
    ok_d, ok_l = rows_hold(problem, np.zeros(problem.n_holds), 1e-9)
    anchor_d, anchor_l = _row_anchors(problem)
    if (~ok_d & (anchor_d < 0)).any() or (~ok_l & (anchor_l < 0)).any():
        return None  # a constant row is broken: no hold helps, let the solver say so
    out = []
    for holds, rows, linear_rows in _parts(problem, np.ones(len(ok_d), bool), ~np.r_[ok_d, ok_l]):
        if len(holds) == problem.n_holds:
            return [(problem, holds)]
        out.append((_part(problem, holds, rows, linear_rows), holds))
    return out


def solve_by_parts(problem: HoldingProblem, solve_one, solver: str, config, *,
                   seed: int = 0, time_limit_s: float | None = None,
                   exact: bool = True, work_limit: WorkLimit | None = None) -> Result:
    """Solve ``problem`` part by part with ``solve_one(part, config, seed=, stop=)``.

    ``exact`` backends (each part solved to optimality) use row generation: the parts
    are those of the disjunctions broken so far (at first: at zero holds; parts with
    none stay at zero), each solved on its own; a disjunction the holds put together
    break joins them (with those they keep by less than :data:`NEAR_S`) and the parts it
    touches are solved again, until no row is broken.
    The relaxation's optimum then satisfies every row, so it is the optimum; the
    bound is the sum of the parts' bounds. Otherwise (greedy) the parts are those of
    :func:`split_components`. The parts are solved smallest first, each within what is
    left of ``time_limit_s``; the result is the worst of the parts' (``optimal`` when
    all are proven, for an ``exact`` backend); the objective and the check are those of
    the whole problem. Should the time run out before the parts' holds keep every row,
    priority planning's holds are returned (termination ``time_limit``) with the parts'
    bounds; priority planning then has a budget of its own (:data:`FALLBACK_MIN_S`, or
    :data:`FALLBACK_SHARE` of the limit if more), so the exact backend's spent limit does
    not starve it. The same holds replace parts' holds that break a row of the whole
    (an aborted solver's point). Without a split (a makespan weight, or a constant row
    broken), the whole problem goes to ``solve_one``.

    An exact ``solve_one`` that takes an ``incumbent`` keyword gets, for its part, the best
    holds of the *whole* problem known so far (they keep every row, so they are feasible
    for any part's relaxation): first priority planning's, polished
    (:func:`~mctp.solvers.lower.fixed_sides.least_holds`), then any better holds repaired
    from a round's broken ones (:func:`~mctp.solvers.lower.fixed_sides.repair_holds`).
    HiGHS uses it as a cutoff. Once the parts' optima sum to the incumbent's total (the
    relaxation's optimum is a lower bound), the incumbent is proven optimal and returned;
    on a time-out it is the answer kept.

    ``work_limit`` (:class:`~mctp.solvers.stop.WorkLimit`): every model ``solve_one``
    solves stops on that much of its solver's deterministic work, and ``time_limit_s``
    becomes a backstop: no step gets a share of it (the first incumbent, the repairs and
    the backend's own priority planning run to their deterministic end, or to the one
    deadline ``time_limit_s`` from the start), so that the answer depends on the machine's
    load only once that deadline is reached.
    """
    return _ByParts(problem, solve_one, solver, config, seed, time_limit_s, exact,
                    work_limit).solve()


@dataclass
class _ByParts:
    """One by-parts solve (see :func:`solve_by_parts`): its inputs, its clock, the best
    holds of the whole problem known so far and the latest round's part results."""

    problem: HoldingProblem
    solve_one: Callable[..., Result]
    solver: str
    config: object
    seed: int
    time_limit_s: float | None
    exact: bool
    work_limit: WorkLimit | None
    start: float = field(init=False, default_factory=time.perf_counter)
    #: Whether ``solve_one`` takes the ``incumbent`` keyword (exact backends only).
    takes_incumbent: bool = field(init=False, default=False)
    #: Holds of the whole problem that keep every row (with an incumbent-taking backend).
    best: np.ndarray | None = field(init=False, default=None)
    #: The latest round's results: ``(holds, disjunctions) bytes -> (hold indices, result)``.
    results: dict[tuple, tuple[np.ndarray, Result]] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.takes_incumbent = self.exact and "incumbent" in inspect.signature(
            self.solve_one).parameters

    # ---------------------------------------------------------------- clock and calls

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def left(self) -> float | None:
        """What is left of the time limit (at least 1 ms), ``None`` without one."""
        return None if self.time_limit_s is None else max(
            self.time_limit_s - (time.perf_counter() - self.start), 1e-3)

    def share(self, fraction: float) -> float | None:
        """``fraction`` of the time limit (all of it under a work limit: one deadline)."""
        if self.time_limit_s is None:
            return None
        return self.time_limit_s if self.work_limit is not None else \
            fraction * self.time_limit_s

    def run(self, part: HoldingProblem, limit: float | None, incumbent=None) -> Result:
        """``solve_one`` on ``part`` within ``limit`` (and the work limit, if any)."""
        timer = time_limit(limit)
        stop = timer if self.work_limit is None else timer | self.work_limit
        if self.takes_incumbent:
            return self.solve_one(part, self.config, seed=self.seed, stop=stop,
                                  incumbent=incumbent)
        return self.solve_one(part, self.config, seed=self.seed, stop=stop)

    # ---------------------------------------------------------------- the solve

    def solve(self) -> Result:
        if split_components(self.problem) is None:
            return self.run(self.problem, self.time_limit_s)
        if self.takes_incumbent:
            first = solve_by_parts(self.problem, greedy.solve_one, "greedy",
                                   greedy.GreedyConfig(),
                                   time_limit_s=self.share(INCUMBENT_SHARE), exact=False)
            if first.holds_s is not None and first.is_feasible():
                self.best = least_holds(self.problem, np.array(first.holds_s))
        outcome = self.rounds()
        return outcome if isinstance(outcome, Result) else self.finish(*outcome)

    def rounds(self) -> Result | tuple[np.ndarray, int]:
        """Row generation (exact backends) or one pass over the parts: the holds of the
        last round and the number of rounds, or the answer when a round ends the solve."""
        problem, exact = self.problem, self.exact
        holds = np.zeros(problem.n_holds)
        ok_d, ok_l = rows_hold(problem, holds)
        active = ~ok_d if exact else np.ones(problem.n_disjunctions, dtype=bool)
        need = ~np.r_[ok_d, ok_l]
        solved: dict[tuple, Result] = {}
        rounds = 0
        while need.any():
            rounds += 1
            parts = _parts(problem, active, need if not exact else np.r_[active, ~ok_l])
            stopped = self.solve_parts(parts, solved)
            if stopped is not None:
                return stopped
            holds = np.zeros(problem.n_holds)
            for index, result in self.results.values():
                holds[index] = result.holds_s
            if not exact:
                break
            ok_d, ok_l = rows_hold(problem, holds)
            broken = ~ok_d & ~active
            if not broken.any():
                break
            if self.best is not None:
                proven = self.incumbent_proven(rounds)
                if proven is not None:
                    return proven
                self.improve_incumbent(holds, active)
            if self.time_limit_s is not None and \
                    time.perf_counter() - self.start > self.time_limit_s:
                return self.fallback()
            active |= broken | ~rows_hold(problem, holds, -NEAR_S)[0]
            need = np.r_[active, ~ok_l]
        return holds, rounds

    def solve_parts(self, parts, solved: dict[tuple, Result]) -> Result | None:
        """Each part of a round, smallest first (a part solved before is not solved again);
        the answer when one has no holds (then the solve ends), else None."""
        self.results = {}
        for index, rows, linear_rows in sorted(parts, key=lambda p: (len(p[1]), len(p[0]))):
            key = (index.tobytes(), rows.tobytes())
            if key not in solved:
                solved[key] = self.run(_part(self.problem, index, rows, linear_rows),
                                       self.left(),
                                       None if self.best is None else self.best[index])
            result = solved[key]
            if result.holds_s is None:
                if not self.exact or result.termination == "infeasible":
                    return lower_result(self.solver, None, result.termination, self.elapsed(),
                                        message=result.message)
                return self.fallback(result)
            self.results[key] = (index, result)
        return None

    def incumbent_proven(self, rounds: int) -> Result | None:
        """The incumbent as the optimum, once the parts' proven bounds reach its total."""
        proven = [r for _, r in self.results.values()]
        if not all(r.termination == "optimal" and r.bound is not None for r in proven):
            return None
        low = float(sum(r.bound for r in proven))
        value = self.problem.objective(self.best)
        if low < value - max(1e-6, 1e-6 * abs(value)):
            return None
        return lower_result(self.solver, self.best.tolist(), "optimal", self.elapsed(), value,
                            value, extras={"parts": len(proven), "rounds": rounds,
                                           "incumbent_optimal": True})

    def improve_incumbent(self, holds: np.ndarray, active: np.ndarray) -> None:
        """The round's holds repaired into feasible ones, kept if better than the best."""
        if self.work_limit is not None:  # deterministic: its own steps, the one deadline
            deadline = None if self.time_limit_s is None else self.start + self.time_limit_s
        else:
            deadline = time.perf_counter() + (
                REPAIR_S if self.time_limit_s is None else
                min(REPAIR_S, REPAIR_SHARE * self.time_limit_s))
        better = repair_holds(self.problem, holds, keep=active, deadline=deadline)
        if better is not None and \
                self.problem.objective(better) < self.problem.objective(self.best):
            self.best = better

    def fallback(self, result: Result | None = None) -> Result:
        """Out of time (or work) without holds that keep every row: the incumbent or else
        priority planning's holds, with the relaxation's bound (each part's, 0 where
        unknown)."""
        problem, solver, limit = self.problem, self.solver, self.time_limit_s
        if result is not None and result.termination == "infeasible":
            return lower_result(solver, None, "infeasible", self.elapsed(),
                                message=result.message)
        bound = float(sum(r.bound or 0.0 for _, r in self.results.values()))
        if result is not None and result.bound is not None:
            bound += result.bound
        stopped = "time_limit"
        if self.work_limit is not None and (limit is None or self.elapsed() < limit):
            stopped = "iteration_limit"  # the work limit, not the clock
        reached = "time limit" if stopped == "time_limit" else "work limit"
        if self.best is not None:
            return lower_result(solver, self.best.tolist(), stopped, self.elapsed(),
                                problem.objective(self.best), bound, f"{reached} reached: the "
                                "best holds found (priority planning's, improved), with the "
                                "bound of the parts")
        rescue = solve_by_parts(problem, greedy.solve_one, "greedy", greedy.GreedyConfig(),
                                time_limit_s=None if limit is None else
                                max(FALLBACK_SHARE * limit, FALLBACK_MIN_S), exact=False)
        if rescue.holds_s is None:
            return lower_result(solver, None, stopped, self.elapsed(),
                                message=f"no feasible hold found within the {reached}")
        return lower_result(solver, rescue.holds_s, stopped, self.elapsed(), rescue.objective,
                            bound, f"{reached} reached: priority planning's holds, with the "
                            "bound of the parts")

    def finish(self, holds: np.ndarray, rounds: int) -> Result:
        """The answer from the last round's holds: checked against the whole problem, the
        worst of the parts' terminations, the sum of their bounds."""
        problem, exact = self.problem, self.exact
        parts_done = [r for _, r in self.results.values()]
        messages = [r.message for r in parts_done if r.message]
        ok, broken_rows = check_holds(problem, holds, tol=1e-5)
        if not ok and exact:  # an aborted solver's point: priority planning's holds instead
            rescued = self.fallback()
            if rescued.holds_s is not None:
                return rescued
        termination = _worst(parts_done, "optimal" if exact else "converged")
        if not ok:
            termination = "error"
            messages.append(f"{len(broken_rows)} disjunctions broken by the solution")
        value = problem.objective(holds)
        bound = None
        if exact and all(r.bound is not None for r in parts_done):
            bound = value if termination == "optimal" else float(
                sum(r.bound for r in parts_done))
        return lower_result(self.solver, holds.tolist(), termination, self.elapsed(), value,
                            bound, "; ".join(messages), feasible=ok,
                            extras={"parts": len(parts_done), "rounds": rounds})


def _worst(parts: list[Result], best: str) -> str:
    """The termination of the whole from its parts': the worst of their statuses
    (``error`` over ``timeout`` over a work limit's stop over ``feasible`` over
    ``optimal``)."""
    statuses = {r.status for r in parts}
    out = best
    if "feasible" in statuses:
        out = "converged" if best == "converged" else "unknown"
    if any(r.termination == "iteration_limit" for r in parts):
        out = "iteration_limit"
    if "timeout" in statuses:
        out = "time_limit"
    if "error" in statuses:
        out = "error"
    return out
