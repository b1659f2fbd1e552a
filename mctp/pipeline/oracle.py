"""The lower level inside the upper search: :class:`HoldOracle`, and the rule for which
part of a plan's holding problem is solved.

A plan conflict-free at zero holds needs only the rows of its movements concurrent at
zero holds (:func:`at_zero_holds`); the hold loop and the final lower solve
(:func:`final_holding`) follow the same rule.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from mctp.errors import OutOfTimeError
from mctp.models.lower import build_holding_problem, check_holds
from mctp.models.upper import evaluate
from mctp.pipeline.built_legs import plan_legs
from mctp.pipeline.levels import Lower
from mctp.pipeline.problems import Problems
from mctp.solvers.registry import get_lower
from mctp.solvers.stop import WorkLimit

#: Work of each lower solve inside the upper search, per model it solves (a plan's holds
#: need not be proven optimal to rank it; on the limit the exact backends return their
#: best or priority planning's holds, an upper bound on the plan's holding): a
#: deterministic limit, so that the search's plan does not depend on the machine's load,
#: set well above the nodes and deterministic time that the loop's holding problems take
#: (``benchmarks/loop.py`` measures them).
LOOP_WORK_LIMIT = WorkLimit(nodes=200, deterministic_s=2.0)
#: Wall-clock backstop (s) of each lower solve inside the upper search: far above what
#: one takes under :data:`LOOP_WORK_LIMIT`, so that a normal run never reaches it; a
#: solve that does is counted in the plan's ``stats["loop"]["wall_stops"]`` (its holds
#: then depend on the load).
LOOP_TIME_LIMIT_S = 30.0
#: Under a search time limit (``--time-limit``) each lower solve of the loop is also cut
#: at this many seconds: such a search depends on the clock anyway (how many generations
#: it runs), and the cap keeps one hard plan of an early generation from taking a large
#: share of its budget. A solve stopped there counts in ``wall_stops`` too.
LOOP_TIMED_LIMIT_S = 2.0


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
            holding, settled = at_zero_holds(functools.partial(self.holding, plan))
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


def at_zero_holds(build) -> tuple:
    """``(holding problem, settled)`` of a plan: ``build(concurrent_only=True)`` (the rows
    of the movements concurrent at zero holds, ``exact`` mode) and whether zero holds keep
    it conflict-free (then they keep the whole problem so, :func:`~mctp.models.lower.
    build_holding_problem`); when they do not, the whole problem, ``build()``."""
    part = build(concurrent_only=True)
    if check_holds(part, np.zeros(part.n_holds))[0]:
        return part, True
    return (build() if part.concurrent_only else part), False


def final_holding(problem, plan, cache, terminal_xyz, rules):
    """The holding problem of the final lower solve: the rows of the concurrent movements
    when zero holds keep them (zero holds are then the optimum of the whole problem too,
    and every backend answers them), else the whole problem (:func:`at_zero_holds`)."""
    return at_zero_holds(functools.partial(build_holding_problem, problem, plan, cache,
                                           terminal_xyz, rules))[0]


def loop_oracle(problems: Problems, lower: Lower, deadline: float | None) -> HoldOracle:
    """The :class:`HoldOracle` of the upper search: ``lower``'s loop backend, screened by
    priority planning (``greedy``) unless it is that one, its legs built on demand.

    Parameters
    ----------
    problems
        The scenario's problems.
    lower
        The lower level (its ``loop``).
    deadline
        ``time.perf_counter()`` value when the search's time is up (``None``: no limit).
    """
    screen = None if lower.loop_name == "greedy" else get_lower("greedy").load()
    return HoldOracle(problems.problem, problems.legs, problems.terminal_xyz, problems.rules,
                      lower.loop, screen=screen, time_limit_s=LOOP_TIME_LIMIT_S,
                      work_limit=LOOP_WORK_LIMIT, deadline=deadline,
                      prepare_legs=problems.flight_data.build_missing)
