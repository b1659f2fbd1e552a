"""The holding-time assignment on OR-Tools CP-SAT, on the same data as the MILP.

Times become integers in :data:`UNITS_PER_S` units (1 ms). Every difference bound is
rounded down by one unit more than the rounding of the two event constants can cost, so
that an assignment CP-SAT accepts keeps every conflict apart in real time too; the total
hold then matches the MILP's to within about a millisecond per hold. One Boolean per
disjunction chooses its side (``OnlyEnforceIf``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.results import LowerResult

#: Integer time units per second.
UNITS_PER_S = 1000


def solve(problem: HoldingProblem, *, time_limit_s: float | None = 60.0,
          workers: int = 2) -> LowerResult:
    """Solve the holding problem with CP-SAT; holds are returned in seconds."""
    from ortools.sat.python import cp_model

    start = time.perf_counter()
    if problem.n_holds == 0:
        return LowerResult("cpsat", (), "optimal", 0.0, 0.0, 0.0)
    scale = UNITS_PER_S
    cap_s = problem.hold_cap_s if math.isfinite(problem.hold_cap_s) else problem.horizon_s * 2
    cap = int(math.floor(cap_s * scale))
    model = cp_model.CpModel()
    h = [model.NewIntVar(0, cap, f"h{i}") for i in range(problem.n_holds)]
    const = np.rint(problem.event_const * scale).astype(np.int64)

    def diff(x: int, y: int):
        return (int(const[x] - const[y]) + sum(h[i] for i in range(problem.event_first[x],
                                                                    problem.event_last[x]))
                - sum(h[i] for i in range(problem.event_first[y], problem.event_last[y])))

    for k, (x1, y1, x2, y2) in enumerate(problem.disjunctions):
        c1 = int(math.floor(problem.bounds[k, 0] * scale)) - 1
        c2 = int(math.floor(problem.bounds[k, 1] * scale)) - 1
        side = model.NewBoolVar(f"z{k}")
        model.Add(diff(x1, y1) <= c1).OnlyEnforceIf(side)
        model.Add(diff(x2, y2) <= c2).OnlyEnforceIf(side.Not())
    model.Minimize(sum(h))
    solver = cp_model.CpSolver()
    if time_limit_s is not None:
        solver.parameters.max_time_in_seconds = float(time_limit_s)
    solver.parameters.num_workers = workers
    code = solver.Solve(model)
    runtime = time.perf_counter() - start
    if code == cp_model.INFEASIBLE:
        return LowerResult("cpsat", None, "infeasible", runtime, message="no hold assignment "
                           "avoids every conflict within the hold cap")
    if code not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return LowerResult("cpsat", None, "timeout", runtime, message="no feasible hold found")
    holds = np.array([solver.Value(v) for v in h], dtype=float) / scale
    ok, broken = check_holds(problem, holds, tol=1e-6)
    status = "optimal" if code == cp_model.OPTIMAL else "timeout"
    if not ok:
        status = "error"
    return LowerResult("cpsat", tuple(holds.tolist()), status, runtime, float(holds.sum()),
                       solver.BestObjectiveBound() / scale,
                       "" if ok else f"{len(broken)} disjunctions broken by the solution")
