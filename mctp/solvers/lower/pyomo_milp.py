"""The holding-time assignment as a Pyomo MILP, solved by HiGHS or CBC.

One binary per disjunction (per forbidden interval, leg-hover window, hover pair or
station pair) chooses which of its two difference constraints holds. Priority planning
(:mod:`.greedy`) runs first: its total hold bounds the optimum's, so the total hold is
capped by it and each row's big-M constant is the most its difference can exceed its
bound under that cap (else they come from the problem's horizon and hold cap).
The registry solves it by parts and row generation
(:func:`~mctp.solvers.lower.by_parts.solve_by_parts`). Each sortie's landing minus its take-off
is at most the endurance. In grid mode the holds are integer multiples of ``dt_s``.
Objective: the total hold (f4), plus the problem's makespan weight times the latest
end-station arrival.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError
from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.lower import greedy
from mctp.solvers.pyomo_support import cbc_executable, pyomo_termination
from mctp.solvers.results import Result, lower_result
from mctp.solvers.stop import StoppingCriterion, time_limit


def _model(problem: HoldingProblem, total_cap: float | None = None):
    """The MILP; with ``total_cap`` (the total hold of a known feasible assignment) the
    total hold is bounded by it and each row's big-M is the most its difference can
    then exceed its bound (every optimum is kept; the LP relaxation is much tighter)."""
    import pyomo.environ as pyo

    m = pyo.ConcreteModel()
    H = range(problem.n_holds)
    K = range(problem.n_disjunctions)
    cap = problem.hold_cap_s if math.isfinite(problem.hold_cap_s) else None
    if problem.mode == "grid":
        # holds in whole steps: h = dt * n with n integer
        steps_cap = None if cap is None else math.floor(cap / problem.dt_s + 1e-9)
        m.n = pyo.Var(H, domain=pyo.NonNegativeIntegers, bounds=(0, steps_cap))
        hold = {i: problem.dt_s * m.n[i] for i in H}
    else:
        m.h = pyo.Var(H, bounds=(0.0, cap))
        hold = m.h
    m.z = pyo.Var(K, domain=pyo.Binary)
    big = problem.big_m()
    const, first, last = problem.event_const, problem.event_first, problem.event_last

    def diff(x: int, y: int):
        lo, hi = max(first[x], first[y]), min(last[x], last[y])
        shared = range(lo, hi) if lo < hi else range(0)
        return (const[x] - const[y] + sum(hold[i] for i in range(first[x], last[x])
                                          if i not in shared)
                - sum(hold[i] for i in range(first[y], last[y]) if i not in shared))

    d = problem.disjunctions
    if total_cap is None:
        big_1 = big_2 = np.full(len(d), big)
    else:  # a difference of events is at most its constants' plus the total hold
        big_1 = np.maximum(const[d[:, 0]] - const[d[:, 1]] + total_cap - problem.bounds[:, 0],
                           0.0) + 1.0
        big_2 = np.maximum(const[d[:, 2]] - const[d[:, 3]] + total_cap - problem.bounds[:, 1],
                           0.0) + 1.0
        m.total_cap = pyo.Constraint(expr=sum(hold[i] for i in H) <= total_cap + 1e-6)
    m.left = pyo.Constraint(K, rule=lambda mm, k: diff(*d[k, :2])
                            <= problem.bounds[k, 0] + float(big_1[k]) * mm.z[k])
    m.right = pyo.Constraint(K, rule=lambda mm, k: diff(*d[k, 2:])
                             <= problem.bounds[k, 1] + float(big_2[k]) * (1 - mm.z[k]))
    def at_most(expr, bound: float):
        if isinstance(expr, int | float):  # no hold in it: settled now
            return pyo.Constraint.Feasible if expr <= bound + 1e-9 else pyo.Constraint.Infeasible
        return expr <= bound

    m.sortie = pyo.Constraint(range(len(problem.linear)), rule=lambda mm, k: at_most(
        diff(*problem.linear[k]), problem.linear_bounds[k]))
    total = sum(hold[i] for i in H)
    if problem.makespan_weight and len(problem.end_events):
        m.makespan = pyo.Var(bounds=(0.0, None))
        m.finish = pyo.Constraint(range(len(problem.end_events)), rule=lambda mm, r: diff(
            int(problem.end_events[r]), 0) <= mm.makespan)
        total = total + problem.makespan_weight * m.makespan
    m.obj = pyo.Objective(expr=total)
    return m, hold


@dataclass(frozen=True)
class MilpConfig:
    """The holding MILP's parameters: ``mip_gap``, the relative MIP gap (default 1e-6)."""

    mip_gap: float = 1e-6

    def __post_init__(self) -> None:
        if not 0.0 <= self.mip_gap < 1.0:
            raise InputError(f"parameter 'mip_gap' must be in [0, 1), got {self.mip_gap}")


def solve_highs(problem: HoldingProblem, config: MilpConfig | None = None, *, seed: int = 0,
                stop: StoppingCriterion | None = None) -> Result:
    """One holding MILP of the whole of ``problem``, solved by HiGHS."""
    return solve_one(problem, config, solver="highs", seed=seed, stop=stop)


def solve_cbc(problem: HoldingProblem, config: MilpConfig | None = None, *, seed: int = 0,
              stop: StoppingCriterion | None = None) -> Result:
    """One holding MILP of the whole of ``problem``, solved by CBC."""
    return solve_one(problem, config, solver="cbc", seed=seed, stop=stop)


def solve_one(problem: HoldingProblem, config: MilpConfig | None = None, *,
              solver: str = "highs", seed: int = 0,
              stop: StoppingCriterion | None = None) -> Result:
    """One MILP of the whole of ``problem`` solved by ``solver`` (``highs`` or ``cbc``).

    The registry solves by parts around it
    (:func:`~mctp.solvers.lower.by_parts.solve_by_parts`). ``seed`` is unused (both
    solvers run on their defaults); ``stop``'s time limit is the solver's.
    """
    import pyomo.environ as pyo

    if solver not in ("highs", "cbc"):
        raise InputError(f"unknown MILP solver '{solver}'; choose from: highs, cbc")
    config = config or MilpConfig()
    mip_gap = config.mip_gap
    time_limit_s = None if stop is None else stop.time_limit_s
    start = time.perf_counter()
    if problem.n_holds == 0:
        return lower_result(solver, (), "optimal", 0.0, 0.0, 0.0)
    total_cap = None
    if not problem.makespan_weight:
        # priority planning's total hold bounds the optimum's: tighter big-M constants
        first = greedy.solve_one(problem, stop=time_limit(
            None if time_limit_s is None else 0.2 * time_limit_s))
        if first.status == "feasible" and first.objective is not None:
            total_cap = float(first.objective)
    model, hold = _model(problem, total_cap)
    if solver == "highs":
        opt = pyo.SolverFactory("appsi_highs")
        if time_limit_s is not None:
            opt.config.time_limit = float(time_limit_s)
        opt.config.mip_gap = mip_gap
        # rows within 1e-8 s (the default 1e-6 can leave a row just outside check_holds)
        opt.highs_options = {"mip_feasibility_tolerance": 1e-8}
        res = opt.solve(model, load_solutions=False)
    elif solver == "cbc":
        exe = cbc_executable()
        if exe is None:
            raise InputError("lower solver 'cbc' needs a CBC executable on PATH or PuLP "
                             "installed (pip install pulp)")
        opt = pyo.SolverFactory("cbc", executable=exe)
        options = {"ratioGap": mip_gap}
        if time_limit_s is not None:
            options["sec"] = float(time_limit_s)
        res = opt.solve(model, options=options, load_solutions=False)
    else:
        raise InputError(f"unknown MILP solver '{solver}'; choose from: highs, cbc")
    termination = pyomo_termination(res.solver.termination_condition)
    optimal = termination == "optimal"
    infeasible = termination == "infeasible"
    has = len(res.solution) > 0
    if has:
        model.solutions.load_from(res)
    bound = getattr(res.problem, "lower_bound", None)
    runtime = time.perf_counter() - start
    if infeasible:
        return lower_result(solver, None, "infeasible", runtime, message="no hold assignment "
                            "avoids every conflict within the hold cap")
    if not optimal and termination not in ("time_limit", "iteration_limit"):
        termination = "time_limit"  # stopped short (CBC's aborted runs say little more)
    if not has:
        return lower_result(solver, None, termination, runtime,
                            message="no feasible hold found")
    values = [pyo.value(hold[i], exception=False) for i in range(problem.n_holds)]
    if any(v is None for v in values):  # an aborted CBC run may load an incomplete point
        return lower_result(solver, None, termination, runtime, message="no feasible hold "
                            "found (the solver's last point leaves holds unset)")
    holds = np.array([max(0.0, float(v)) for v in values])
    if problem.mode == "grid":
        holds = np.rint(holds / problem.dt_s) * problem.dt_s
    ok, broken = check_holds(problem, holds, tol=1e-5)
    if not ok and not optimal:  # an aborted solve (CBC) may hand back a broken point
        return lower_result(solver, None, termination, runtime, message="no feasible hold "
                            f"found ({len(broken)} disjunctions broken by the last point)")
    if not ok:
        termination = "error"
    bound_f = float(bound) if bound is not None and math.isfinite(float(bound)) else None
    value = problem.objective(holds)
    return lower_result(solver, holds.tolist(), termination, runtime, value,
                        value if optimal else bound_f,
                        "" if ok else f"{len(broken)} disjunctions broken by the solution",
                        feasible=ok)

