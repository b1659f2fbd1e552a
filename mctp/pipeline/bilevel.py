"""The whole pipeline: geometry, the upper level with the lower level in its loop, a plan.

``solve(scenario, upper=..., lower=...)`` builds the control network and flight data,
then solves the upper level with the named backend. With a lower backend named, the
paper's bilevel loop runs (section 4.2): for an upper backend whose registry entry has
``holds_in_search`` (``deap``) the best individuals of every generation are deconflicted
by the lower level (``loop_lower``, by default the same backend) and their holding time
joins the fitness as f4, with the longer makespan in f3; the other upper backends search
on hold-free F and only their final plan is deconflicted.
The final plan's holds come from ``lower`` and the returned :class:`Schedule`'s objective
block is the evaluator's verdict with the holds counted. ``lower="none"`` skips it all.

In grid mode (``scenario.conflicts.mode == "grid"``, the paper's reproduction mode)
the lower level sees the 10 s state-time graph; the schedule reports the exact
(continuous) conflicts before and after as always, and the grid's own count beside them.

The schedule's ``stats`` hold the two levels' :class:`~mctp.solvers.results.Result` records
(``stats["upper"]``, ``stats["lower"]``: termination, solution status, status, objective,
bound, gap, runtime, iterations, history, extras), the loop's counts (``stats["loop"]``),
``geometry_s`` and the evaluator's verdict (``feasible``, ``violations``). A solver that
finds nothing raises :class:`~mctp.errors.SolverError`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from mctp.errors import OutOfTimeError, SolverError
from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache, conflict_report
from mctp.geometry.legs.flight_data import FlightData
from mctp.geometry.legs.geometry_cache import cached_flight_data
from mctp.models.lower import build_holding_problem, check_holds
from mctp.models.upper import AllocationProblem, evaluate
from mctp.pipeline.built_legs import on_built_legs, plan_legs
from mctp.pipeline.warmup import wait_for_warm_up
from mctp.plans.schedule import (
    Schedule,
    allocation_plan,
    build_schedule,
    solver_records,
    timelines,
)
from mctp.plans.state_time import state_time_graph
from mctp.scenario.fingerprint import combine, fingerprint_parts
from mctp.solvers.registry import LOWER_BACKENDS, UPPER_BACKENDS, get_lower, get_upper
from mctp.solvers.stop import WorkLimit
from mctp.support.kernel_loading import load_later

#: Work of each lower solve inside the upper search, per model it solves (a plan's holds
#: need not be proven optimal to rank it; on the limit the exact backends return their
#: best or priority planning's holds, an upper bound on the plan's holding): a
#: deterministic limit, so that the search's plan does not depend on the machine's load
#: (the loop's lower solves used to stop at 2 s of wall time: two runs of the same
#: busy-virtual solve gave F 3.8586 and 3.7740). Measured on the 229 holding problems of
#: three busy-virtual loop runs (``benchmarks/loop.py``): HiGHS's parts took at most 33
#: nodes; a limit of 5 nodes gave more holding on 8 of them, 20 on 1, 100 on none; CP-SAT
#: took at most 1.05 s of deterministic time.
LOOP_WORK_LIMIT = WorkLimit(nodes=200, deterministic_s=2.0)
#: Wall-clock backstop (s) of each lower solve inside the upper search: far above what
#: one takes under :data:`LOOP_WORK_LIMIT` (busy-virtual: at most 2.4 s at load 2.3), so
#: that a normal run never reaches it; a solve that does is counted in the plan's
#: ``stats["loop"]["wall_stops"]`` (its holds then depend on the load).
LOOP_TIME_LIMIT_S = 30.0
#: Under a search time limit (``--time-limit``) each lower solve of the loop is also cut
#: at this many seconds, as before the work limit: such a search depends on the clock
#: anyway (how many generations it runs), and the cap keeps one hard plan of an early
#: generation from taking a large share of its budget (busy-virtual's 45 s searches of
#: ``experiments/busy_loop.toml`` at load 7-8: 3-13 generations with solves of 3.4 s on
#: average without it). A solve stopped there counts in ``wall_stops`` too.
LOOP_TIMED_LIMIT_S = 2.0
#: Rows of the upper level's convergence history kept in a plan file.
HISTORY_ROWS = 200


class HoldOracle:
    """The lower level as a function of an allocation (the upper level's answer): its
    holds, memoised.

    Parameters
    ----------
    problem
        The upper level.
    cache
        Forbidden-offset cache over the scenario's legs.
    terminal_xyz
        Terminal positions.
    rules
        The scenario's conflict rules (their ``mode`` picks exact or grid).
    solve_lower
        A lower backend's ``solve`` (:meth:`mctp.solvers.registry.Backend.solve`).
    time_limit_s
        Wall-clock limit (backstop) of each lower solve; the calls that reach it are
        counted in :attr:`wall_stops`. With a ``deadline`` at most ``timed_limit_s``.
    work_limit
        Deterministic work limit of each lower solve (:class:`~mctp.solvers.stop.WorkLimit`;
        ``None``: the wall-clock limit alone).
    timed_limit_s
        Cap of each lower solve when there is a ``deadline`` (:data:`LOOP_TIMED_LIMIT_S`).
    deadline
        ``time.perf_counter()`` value when the upper search's time is up (its time limit):
        the holding problem's build stops at it and each solve is cut to the time left;
        past it a plan that needs holds raises :class:`~mctp.errors.OutOfTimeError`, not
        memoised, and the GA keeps its hold-free F. A call thus overruns the deadline by
        at most one step of the build and the lower backends' own overruns of their cut
        limits.
    screen
        A fast lower backend's ``solve`` (priority planning) tried first: see
        :meth:`__call__`; ``None``: the lower backend alone.
    prepare_legs
        Called with a plan's legs (``(k, j)`` pairs) before its holding problem is built,
        e.g. :meth:`mctp.geometry.legs.flight_data.FlightData.build_missing`, which builds the
        estimated ones on both cores at once.
    """

    def __init__(self, problem, cache, terminal_xyz, rules, solve_lower,
                 time_limit_s: float = LOOP_TIME_LIMIT_S, deadline: float | None = None,
                 screen=None, prepare_legs=None,
                 work_limit: WorkLimit | None = LOOP_WORK_LIMIT,
                 timed_limit_s: float = LOOP_TIMED_LIMIT_S) -> None:
        self.problem, self.cache, self.xyz, self.rules = problem, cache, terminal_xyz, rules
        self.prepare_legs = prepare_legs
        self.solve_lower = solve_lower
        # a time-limited search (a deadline) also caps each solve (LOOP_TIMED_LIMIT_S)
        self.time_limit_s = time_limit_s if deadline is None else min(time_limit_s,
                                                                      timed_limit_s)
        self.work_limit = work_limit
        self.screen = screen
        self.deadline = deadline  # perf_counter time; past it, OutOfTimeError
        self.memo: dict = {}
        self.holds: dict = {}  # plan -> its holds as the lower level's array (if any)
        #: ``(plan, HoldingProblem)`` of the best plan answered so far (the final solve
        #: of that plan reuses it), the problem ``None`` when zero holds settled the plan
        #: without the whole problem (see :meth:`__call__`)
        self.best_holding: tuple | None = None
        self.calls = self.solves = self.screened = self.settled = 0
        self.wall_stops = 0  # lower calls that ran to their wall-clock limit
        self.seconds = 0.0
        self.best_f = math.inf  # the best true F of a plan answered so far

    def holding(self, plan, concurrent_only: bool = False):
        """The :class:`~mctp.models.lower.HoldingProblem` of ``plan``, built by the
        deadline (else :class:`~mctp.errors.OutOfTimeError`); its legs are prepared first
        (``prepare_legs``). ``concurrent_only``: the part of it that zero holds can break
        (:func:`~mctp.models.lower.build_holding_problem`)."""
        if self.prepare_legs is not None and self._left() > 0.0:
            self.prepare_legs(plan_legs(plan))
        return build_holding_problem(self.problem, plan, self.cache, self.xyz, self.rules,
                                     deadline=self.deadline, concurrent_only=concurrent_only)

    def _left(self) -> float:
        return math.inf if self.deadline is None else self.deadline - time.perf_counter()

    def __call__(self, plan) -> dict | None:
        """``{(route, position): seconds}`` of ``plan``, or ``None`` if none is found.

        A plan conflict-free at zero hold needs no solver, nor its whole holding problem:
        in ``exact`` mode the rows of the movements concurrent at zero holds tell
        (``concurrent_only``, what at 200 tasks most plans of a search need). Else the
        whole problem is built and the screen's holds (valid,
        so its F is an upper bound of the plan's true F) settle it when its hold-free F (a
        lower bound) cannot beat the best true F answered so far, or its screened F beats
        it; otherwise (or without screen holds) the lower backend solves it, within
        ``time_limit_s`` and the time left (half of it without screen holds, so that one
        hard plan cannot take the whole budget), and the better holds are kept.

        Raises
        ------
        OutOfTimeError
            Past :attr:`deadline`, when the plan needs holds.
        """
        self.calls += 1
        if plan in self.memo:
            return self.memo[plan]
        t0 = time.perf_counter()
        try:
            holding, settled = _at_zero_holds(functools.partial(self.holding, plan))
            if settled:
                holds = np.zeros(holding.n_holds)
                # a part of the plan's problem (exact mode) is not kept as its problem
                holding = None if holding.concurrent_only else holding
            else:
                holds = self._solve(plan, holding)
        finally:
            self.seconds += time.perf_counter() - t0
        # zero holds settled by the partial problem: no hold (exact mode has no offsets)
        out = None if holds is None else {} if holding is None else holding.plan_holds(holds)
        if holds is not None:
            self.holds[plan] = holds
            f = evaluate(self.problem, plan, out).F
            if f < self.best_f:
                self.best_holding = (plan, holding)
            self.best_f = min(self.best_f, f)
        self.memo[plan] = out
        return out

    def _solve(self, plan, holding) -> np.ndarray | None:
        """Holds of a plan that needs some: the screen's, then the lower backend's when
        the screen found none or cannot tell whether the plan beats the best so far."""
        left = self._left()
        if left <= 0.0:  # the search's time is up: no answer, and none memoised
            raise OutOfTimeError(f"no time left for the holds of {len(plan.routes)} routes")
        holds = None
        if self.screen is not None:
            self.screened += 1
            holds = _valid(holding, self._lower(self.screen, holding,
                                                min(self.time_limit_s, left)))
            if holds is not None:
                low_f = evaluate(self.problem, plan).F  # hold-free: a lower bound
                high_f = evaluate(self.problem, plan, holding.plan_holds(holds)).F
                if low_f >= self.best_f or high_f < self.best_f:
                    # it cannot beat the best so far, or beats it with the screen's holds
                    self.settled += 1
                    return holds
        left = self._left()
        if left <= 0.0:
            if holds is None:
                raise OutOfTimeError("no time left after the screen")
            return holds
        # without the screen's holds at least half the time left stays for other plans
        cut = left if holds is not None else left / 2.0
        self.solves += 1
        exact = _valid(holding, self._lower(self.solve_lower, holding,
                                            min(self.time_limit_s, cut)))
        if exact is not None and (holds is None or
                                  holding.objective(exact) <= holding.objective(holds)):
            holds = exact
        return holds

    def _lower(self, solve_lower, holding, limit_s: float):
        """``solve_lower`` on ``holding`` within ``limit_s`` and :attr:`work_limit`; a
        call that ran for ``limit_s`` or more counts in :attr:`wall_stops` (under a work
        limit every wall-clock check of a lower solve is against that one deadline, so a
        call that stopped on the clock is counted)."""
        t0 = time.perf_counter()
        extra = {} if self.work_limit is None else {"work_limit": self.work_limit}
        result = solve_lower(holding, time_limit_s=limit_s, **extra)
        if time.perf_counter() - t0 >= limit_s:
            self.wall_stops += 1
        return result


def _valid(holding, result) -> np.ndarray | None:
    """The holds of a lower-level ``result`` if it has some that pass
    :func:`~mctp.models.lower.check_holds` on ``holding``, else ``None``."""
    if result.holds_s is None:
        return None
    holds = np.asarray(result.holds_s, dtype=float)
    return holds if check_holds(holding, holds)[0] else None


#: The hold loop's cached kernels (the holding problem's exact conflicts).
LOOP_KERNELS = ("mctp.geometry.conflicts.exact:_candidate_segment_pairs",
                "mctp.geometry.conflicts.exact:_merge_sorted")


def solve_modules(upper: str, lower: str = "none") -> list[str]:
    """What :func:`solve` with these backends (``lower``: the one in the loop) imports
    and runs, for :func:`mctp.support.kernel_loading.load_later`: the libraries the backends
    require, their modules and kernels, and the hold loop's kernels when the upper
    backend holds in its search."""
    backends = [b for b in (UPPER_BACKENDS.get(upper), LOWER_BACKENDS.get(lower))
                if b is not None]
    names = [lib for b in backends for lib in b.requires] + [b.module for b in backends]
    names += [kernel for b in backends for kernel in b.kernels]
    if lower != "none" and backends and backends[0].holds_in_search:
        names += LOOP_KERNELS
    return list(dict.fromkeys(names))


def solve(scenario, upper: str = "deap", lower: str = "none", seed: int = 0,
          time_limit_s: float | None = None, params: dict | None = None,
          progress: bool = False, flight_data: FlightData | None = None,
          loop_lower: str | None = None, lower_time_limit_s: float | None = None,
          cache: bool = False) -> Schedule:
    """Plan ``scenario`` end to end; see the module docstring.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    upper, lower
        Backend names (``mctp solvers`` lists them).
    seed
        Seed of the randomised backends.
    time_limit_s
        Wall-clock limit of the upper level's search.
    params
        Backend parameters (for ``deap``: population, generations, hold_elite, ...).
    progress
        Show progress bars.
    flight_data
        Precomputed flight data of this scenario (else built here).
    loop_lower
        Lower backend inside the upper search (default: ``lower``; ``"none"``: no
        holds in the loop, the final plan is still deconflicted by ``lower``).
    lower_time_limit_s
        Limit of the final lower solve (default: ``time_limit_s``, else the lower
        backend's registry default, 60 s).
    cache
        Read and write the network and legs in the geometry cache
        (:mod:`mctp.geometry.legs.geometry_cache`) when ``flight_data`` is not given.

    Raises
    ------
    SolverError
        When the upper level finds no plan, or the lower level no conflict-free holds.
    """
    upper_backend = get_upper(upper)
    solve_upper = upper_backend.load()
    solve_lower = None if lower == "none" else get_lower(lower).load()
    loop_name = lower if loop_lower is None else loop_lower
    if solve_lower is None:
        loop_name = "none"
    solve_loop = None if loop_name == "none" else get_lower(loop_name).load()
    parts = _fingerprint_in_background(scenario)
    # the search's kernels load from numba's cache while the geometry's workers run
    load_later(solve_modules(upper, loop_name))
    t0 = time.perf_counter()
    geometry = {"geometry_cache": "given"}
    if flight_data is None:  # geometry cache (issue 11)
        flight_data, info = cached_flight_data(scenario, progress=progress, use_cache=cache)
        geometry = {"geometry_cache": info["cache"], "network_s": info.get("network_s"),
                    "routes_s": info.get("routes_s"), "legs_s": info.get("legs_s")}
    geometry_s = time.perf_counter() - t0
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    rules = scenario.conflicts
    if time_limit_s is not None:  # a first run's kernels compile before the time starts
        extra_stats = {"warm_up_wait_s": round(wait_for_warm_up(), 3)}
    else:
        extra_stats = {}
    extra = {}
    oracle = None
    if solve_loop is not None and upper_backend.holds_in_search:
        screen = None if loop_name == "greedy" else get_lower("greedy").load()
        oracle = HoldOracle(problem, cache, xyz, rules, solve_loop, screen=screen,
                            time_limit_s=LOOP_TIME_LIMIT_S, work_limit=LOOP_WORK_LIMIT,
                            deadline=None if time_limit_s is None
                            else time.perf_counter() + time_limit_s,
                            prepare_legs=flight_data.build_missing)
        extra["hold_oracle"] = oracle
    t_upper = time.perf_counter()
    result = solve_upper(problem, seed=seed, time_limit_s=time_limit_s, params=params,
                         progress=progress, **extra)
    upper_s = time.perf_counter() - t_upper
    if result.plan is None or result.evaluation is None:
        raise SolverError(f"upper solver '{upper}' found no plan ({result.status}: "
                          f"{result.message})")
    stats = {"upper": result.to_record(HISTORY_ROWS), "geometry_s": round(geometry_s, 3),
             **geometry, **extra_stats, "upper_s": round(upper_s, 3)}
    # sparse flight data (issue 11): the final plan is scored on built legs
    problem, flight_data, started = on_built_legs(problem, result.plan, flight_data)
    stats.update(legs_built=flight_data.legs_built, final_legs_estimated=started)
    if oracle is not None:
        stats["loop"] = {"lower": loop_name, "plans": len(oracle.memo),
                         "screened": oracle.screened, "settled": oracle.settled,
                         "solves": oracle.solves, "wall_stops": oracle.wall_stops,
                         "seconds": round(oracle.seconds, 3)}
    known = None if oracle is None else oracle.holds.get(result.plan)
    holding = None
    if oracle is not None and oracle.best_holding is not None \
            and oracle.best_holding[0] == result.plan:
        holding = oracle.best_holding[1]
    return _schedule(scenario, problem, result.plan, cache, lower, solve_lower,
                     lower_time_limit_s or time_limit_s,
                     upper=upper, seed=seed, stats=stats, known_holds=known,
                     known_holding=holding, parts=parts)


def _fingerprint_in_background(scenario) -> Future:
    """:func:`~mctp.scenario.fingerprint.fingerprint_parts` of ``scenario`` on a thread of its own.

    The city's hash (shapely's snapping of every footprint, most of it outside the GIL:
    about 0.1 s at 200 tasks) is only needed by the plan at the end; hashed while the
    upper level searches, mostly on one core, it costs the solve next to no wall time.
    """
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mctp-fingerprint")
    parts = pool.submit(fingerprint_parts, scenario)
    pool.shutdown(wait=False)  # the thread ends with its one task
    return parts


def _schedule(scenario, problem, plan, cache, lower, solve_lower, limit_s, *,
              upper: str, seed, stats: dict, known_holds: np.ndarray | None = None,
              known_holding=None, parts: Future | None = None) -> Schedule:
    """Deconflict the allocation ``plan`` with ``solve_lower`` (None: not at all) into a
    Schedule; its legs come from ``cache`` (:class:`~mctp.geometry.conflicts.offsets.
    ForbiddenOffsetCache` over the flight data's legs, which holds the loop's already).

    ``known_holds``: holds the loop found for ``plan`` (the lower level's array); used
    instead of the final solve's answer when that has none or more holding, and they
    pass :func:`~mctp.models.lower.check_holds` on the final holding problem.
    ``known_holding``: the loop's :class:`~mctp.models.lower.HoldingProblem` of ``plan``
    (the same data as a build here: the same legs, rules and settings), else (also when
    the loop settled the plan at zero holds without it) built here.
    A plan whose holds are all zero keeps its hold-free schedule and conflict count.
    ``parts``: the scenario's fingerprint parts under way (else computed here).
    """
    xyz = np.array([t.xyz for t in scenario.terminals])
    rules = scenario.conflicts

    def legs(k: int, j: int):
        return cache.leg((k, j))

    schedule = build_schedule(problem, plan, legs, xyz)
    counts = _conflict_counts(schedule, rules, "before")
    holds: dict = {}
    lower_stats: dict = {}
    t_lower = time.perf_counter()
    if solve_lower is not None:
        holding = known_holding if known_holding is not None else \
            _final_holding(problem, plan, cache, xyz, rules)
        low = solve_lower(holding, time_limit_s=limit_s)
        if _better_known(holding, low, known_holds):  # the loop's holds for this plan
            low = dataclasses.replace(
                low, solution=tuple(known_holds.tolist()), solution_status="feasible",
                objective=holding.objective(known_holds),
                extras={**low.extras, "holds_from_loop": True},
                message=f"the loop's holds ({low.message or low.status})")
        record = low.to_record()
        record["extras"]["disjunctions"] = holding.n_disjunctions
        if holding.concurrent_only:
            record["extras"]["concurrent_only"] = True
        lower_stats["lower"] = record
        if low.holds_s is None:
            raise SolverError(f"lower solver '{lower}' found no conflict-free holds "
                              f"({low.status}: {low.message})")
        holds = holding.plan_holds(low.holds_s)
        if holds:  # else the same schedule as without holds
            schedule = build_schedule(problem, plan, legs, xyz, holds_s=holds)
    lower_stats["lower_s"] = round(time.perf_counter() - t_lower, 3)
    evaluation = evaluate(problem, plan, holds)
    if holds:
        counts.update(_conflict_counts(schedule, rules, "after"))
    else:  # the schedule checked "before"
        counts.update({key.replace("before", "after"): value for key, value in counts.items()})
    parts = fingerprint_parts(scenario) if parts is None else parts.result()
    return dataclasses.replace(
        schedule, scenario=scenario.name, scenario_fingerprint=combine(parts),
        scenario_parts=parts, upper=upper, lower=lower, seed=seed,
        objective=evaluation.as_dict(), conflicts=counts, georef=scenario.city.georef,
        stats={**stats, **lower_stats, "time_buffer_s": float(rules.time_buffer_s),
               "feasible": evaluation.feasible,
               "violations": list(evaluation.violations)})


def _at_zero_holds(build) -> tuple:
    """``(holding problem, settled)`` of a plan: ``build(concurrent_only=True)`` (the rows
    of the movements concurrent at zero holds, ``exact`` mode) and whether zero holds keep
    it conflict-free (then they keep the whole problem so, :func:`~mctp.models.lower.
    build_holding_problem`); when they do not, the whole problem, ``build()``."""
    part = build(concurrent_only=True)
    if check_holds(part, np.zeros(part.n_holds))[0]:
        return part, True
    return (build() if part.concurrent_only else part), False


def _final_holding(problem, plan, cache, xyz, rules):
    """The holding problem of the final lower solve: the rows of the concurrent movements
    when zero holds keep them (zero holds are then the optimum of the whole problem too,
    and every backend answers them), else the whole problem (:func:`_at_zero_holds`)."""
    return _at_zero_holds(functools.partial(build_holding_problem, problem, plan, cache,
                                            xyz, rules))[0]


def _better_known(holding, low, known) -> bool:
    """Whether the loop's ``known`` holds beat the final solve's answer ``low``: it has
    none or more holding, and they are valid on ``holding``."""
    if known is None or len(known) != holding.n_holds or not check_holds(holding, known)[0]:
        return False
    return low.holds_s is None or holding.objective(known) < low.objective - 1e-6


def _conflict_counts(schedule: Schedule, rules, when: str) -> dict:
    """``{when: exact count}``, plus ``grid_<when>`` (the 10 s grid's count) in grid mode."""
    counts = {when: conflict_report(timelines(schedule), rules).count}
    if rules.mode == "grid":
        counts[f"grid_{when}"] = len(state_time_graph(schedule, rules.dt_s)
                                     .grid_conflicts(rules))
    return counts


def hold(scenario, schedule: Schedule, lower: str, time_limit_s: float | None = None,
         flight_data: FlightData | None = None, progress: bool = False,
         cache: bool = False) -> Schedule:
    """Re-solve the lower level for a plan's routes, discarding its holds.

    Parameters
    ----------
    scenario
        The scenario the plan was made for.
    schedule
        The plan (its routes are kept; its holds and timings are recomputed).
    lower
        Lower backend name.
    time_limit_s
        Limit of the lower solve (default: the backend's registry default, 60 s).
    flight_data
        Precomputed flight data of this scenario (else computed here, as ``solve`` does,
        so that the scores match those of the plan's own solve).
    progress
        Show progress bars while building the geometry.
    cache
        Use the geometry cache, as in :func:`solve`.
    """
    solve_lower = get_lower(lower).load()
    t0 = time.perf_counter()
    if flight_data is None:  # geometry cache (issue 11)
        flight_data, _ = cached_flight_data(scenario, progress=progress, use_cache=cache)
    geometry_s = time.perf_counter() - t0
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    plan = allocation_plan(schedule, problem)
    # sparse flight data (issue 11): the plan is scored on built legs
    problem, flight_data, _ = on_built_legs(problem, plan, flight_data)
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    upper_record, _ = solver_records(schedule.stats)
    stats = {"upper": upper_record, "geometry_s": round(geometry_s, 3),
             "held_from": schedule.lower}
    return _schedule(scenario, problem, plan, cache, lower, solve_lower,
                     time_limit_s, upper=schedule.upper,
                     seed=schedule.seed, stats=stats)
