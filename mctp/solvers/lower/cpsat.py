"""The holding-time assignment on OR-Tools CP-SAT, on the same data as the MILP.

Times become integers in :data:`UNITS_PER_S` units (1 ms). Every difference bound is
rounded down by one unit more than the rounding of the two event constants can cost, so
that an assignment CP-SAT accepts keeps every conflict apart in real time too; the total
hold then matches the MILP's to within about a millisecond per hold. In grid mode one
unit is one ``dt_s`` step and nothing is rounded. One Boolean per disjunction chooses
its side (``OnlyEnforceIf``); sortie rows are plain linear constraints. A makespan
weight ``w`` becomes the objective ``round(1/w) * total hold + makespan``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError
from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.results import Result, lower_result
from mctp.solvers.stop import StoppingCriterion

#: Integer time units per second.
UNITS_PER_S = 1000


@dataclass(frozen=True)
class CpsatConfig:
    """CP-SAT's parameters.

    ``workers``: CP-SAT search workers. One worker with the full LP relaxation
    (``linearization_level = 2``) proves these models fastest: the disjunctions' big-M
    relaxation gives the bound that the default 2-worker portfolio lacks.
    """

    workers: int = 1

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise InputError(f"cpsat: parameter 'workers' must be >= 1, got {self.workers}")


@dataclass(frozen=True)
class _Units:
    """Integer time units: ``scale`` per second, bounds rounded down by ``margin`` more."""

    scale: float
    margin: int
    grid: bool

    @classmethod
    def of(cls, problem: HoldingProblem) -> _Units:
        # grid mode: one unit is one step and every constant is whole; else 1 ms units
        grid = problem.mode == "grid"
        return cls(1.0 / problem.dt_s if grid else UNITS_PER_S, 0 if grid else 1, grid)

    def down(self, seconds: float) -> int:
        """A bound of ``seconds`` in units, rounded so that it keeps in real time."""
        return int(math.floor(seconds * self.scale + (1e-6 if self.grid else 0.0))) \
            - self.margin


def _model(problem: HoldingProblem, units: _Units, incumbent):
    """The CP-SAT model of ``problem``: ``(model, hold variables)`` (see the module notes)."""
    from ortools.sat.python import cp_model

    scale = units.scale
    cap_s = problem.hold_cap_s if math.isfinite(problem.hold_cap_s) else problem.horizon_s * 2
    cap = int(math.floor(cap_s * scale + 1e-9))
    model = cp_model.CpModel()
    h = [model.NewIntVar(0, cap, f"h{i}") for i in range(problem.n_holds)]
    const = np.rint(problem.event_const * scale).astype(np.int64)
    first, last = problem.event_first, problem.event_last

    def diff(x: int, y: int):
        lo, hi = max(first[x], first[y]), min(last[x], last[y])
        xs = [i for i in range(first[x], last[x]) if not lo <= i < hi]
        ys = [i for i in range(first[y], last[y]) if not lo <= i < hi]
        return int(const[x] - const[y]) + sum(h[i] for i in xs) - sum(h[i] for i in ys)

    for k, (x1, y1, x2, y2) in enumerate(problem.disjunctions):
        side = model.NewBoolVar(f"z{k}")
        model.Add(diff(x1, y1) <= units.down(problem.bounds[k, 0])).OnlyEnforceIf(side)
        model.Add(diff(x2, y2) <= units.down(problem.bounds[k, 1])).OnlyEnforceIf(side.Not())
    for (x, y), c in zip(problem.linear, problem.linear_bounds, strict=True):
        model.Add(diff(x, y) <= units.down(c))
    objective = sum(h)
    weight = problem.makespan_weight
    if weight and len(problem.end_events):
        # the weight is applied in whole units: scale the hold sum to keep it exact
        finish = model.NewIntVar(0, int(const.max()) + cap * problem.n_holds, "makespan")
        for e in problem.end_events:
            model.Add(diff(int(e), 0) <= finish)
        ratio = max(1, round(1.0 / weight))
        objective = ratio * sum(h) + finish
    model.Minimize(objective)
    if incumbent is not None:
        for var, value in zip(h, np.asarray(incumbent, dtype=float), strict=True):
            model.AddHint(var, min(cap, max(0, int(math.ceil(value * scale - 1e-6)))))
    return model, h


def _solver(config: CpsatConfig, stop: StoppingCriterion | None, seed: int):
    """A CP-SAT solver with the limits of ``stop``, ``config``'s workers and ``seed``."""
    from ortools.sat.python import cp_model

    time_limit_s = None if stop is None else stop.time_limit_s
    work = None if stop is None else stop.work_limit
    solver = cp_model.CpSolver()
    if time_limit_s is not None:
        solver.parameters.max_time_in_seconds = float(time_limit_s)
    if work is not None:
        solver.parameters.max_deterministic_time = float(work.deterministic_s)
    solver.parameters.num_workers = config.workers
    if seed:
        solver.parameters.random_seed = int(seed)
    solver.parameters.linearization_level = 2
    return solver


def solve_one(problem: HoldingProblem, config: CpsatConfig | None = None, *, seed: int = 0,
              stop: StoppingCriterion | None = None, incumbent=None) -> Result:
    """One CP-SAT model of the whole of ``problem``; holds are returned in seconds.

    ``seed`` is CP-SAT's random seed; ``stop``'s time limit its ``max_time_in_seconds``
    and its work limit's ``deterministic_s`` its ``max_deterministic_time`` (with one
    worker CP-SAT is then deterministic; a stop there ends as ``iteration_limit``);
    ``incumbent`` (feasible holds known beforehand) becomes CP-SAT's solution hint.
    The registry solves by parts around it
    (:func:`~mctp.solvers.lower.by_parts.solve_by_parts`).
    """
    from ortools.sat.python import cp_model

    config = config or CpsatConfig()
    work = None if stop is None else stop.work_limit
    start = time.perf_counter()
    if problem.n_holds == 0:
        return lower_result("cpsat", (), "optimal", 0.0, 0.0, 0.0)
    units = _Units.of(problem)
    model, h = _model(problem, units, incumbent)
    solver = _solver(config, stop, seed)
    code = solver.Solve(model)
    runtime = time.perf_counter() - start
    stopped = "time_limit"
    if work is not None and solver.deterministic_time >= 0.999 * work.deterministic_s:
        stopped = "iteration_limit"
    if code == cp_model.INFEASIBLE:
        return lower_result("cpsat", None, "infeasible", runtime, message="no hold assignment "
                            "avoids every conflict within the hold cap")
    if code not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return lower_result("cpsat", None, stopped, runtime,
                            message="no feasible hold found")
    scale = units.scale
    holds = np.array([solver.Value(v) for v in h], dtype=float) / scale
    ok, broken = check_holds(problem, holds, tol=1e-6)
    termination = "optimal" if code == cp_model.OPTIMAL else stopped
    if not ok:
        termination = "error"
    bound = solver.BestObjectiveBound() / scale
    weight = problem.makespan_weight
    if weight and len(problem.end_events):
        bound = solver.BestObjectiveBound() / scale / max(1, round(1.0 / weight))
    return lower_result("cpsat", holds.tolist(), termination, runtime, problem.objective(holds),
                        bound, "" if ok else f"{len(broken)} disjunctions broken by the "
                        "solution", feasible=ok)
