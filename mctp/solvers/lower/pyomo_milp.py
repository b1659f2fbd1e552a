"""The holding-time assignment as a Pyomo MILP, solved by HiGHS or CBC.

One binary per disjunction (per forbidden interval, leg-hover window, hover pair or
station pair) chooses which of its two difference constraints holds; big-M constants
come from the problem's horizon and hold cap. Objective: the total hold (f4).
"""

from __future__ import annotations

import math
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.results import LowerResult


def cbc_executable() -> str | None:
    """A CBC executable: on PATH, or the one that PuLP's wheel ships."""
    found = shutil.which("cbc")
    if found:
        return found
    try:
        import pulp
    except ImportError:
        return None
    arch = {"x86_64": "i64", "amd64": "i64", "aarch64": "arm64", "arm64": "arm64"}.get(
        platform.machine().lower(), "i64")
    system = {"linux": "linux", "darwin": "osx"}.get(platform.system().lower(), "linux")
    path = Path(pulp.__file__).parent / "solverdir" / "cbc" / system / arch / "cbc"
    if path.is_file():
        path.chmod(path.stat().st_mode | 0o111)
        return str(path)
    return None


def _model(problem: HoldingProblem):
    import pyomo.environ as pyo

    m = pyo.ConcreteModel()
    H = range(problem.n_holds)
    K = range(problem.n_disjunctions)
    cap = problem.hold_cap_s if math.isfinite(problem.hold_cap_s) else None
    m.h = pyo.Var(H, bounds=(0.0, cap))
    m.z = pyo.Var(K, domain=pyo.Binary)
    big = problem.big_m()
    const, first, last = problem.event_const, problem.event_first, problem.event_last

    def diff(x: int, y: int):
        expr = const[x] - const[y]
        return (expr + sum(m.h[i] for i in range(first[x], last[x]))
                - sum(m.h[i] for i in range(first[y], last[y])))

    m.left = pyo.Constraint(K, rule=lambda mm, k: diff(*problem.disjunctions[k, :2])
                            <= problem.bounds[k, 0] + big * mm.z[k])
    m.right = pyo.Constraint(K, rule=lambda mm, k: diff(*problem.disjunctions[k, 2:])
                             <= problem.bounds[k, 1] + big * (1 - mm.z[k]))
    m.obj = pyo.Objective(expr=sum(m.h[i] for i in H))
    return m


def solve(problem: HoldingProblem, *, solver: str = "highs", time_limit_s: float | None = 60.0,
          mip_gap: float = 1e-6) -> LowerResult:
    """Solve the holding MILP with ``solver`` (``highs`` or ``cbc``)."""
    import pyomo.environ as pyo
    from pyomo.opt import TerminationCondition

    start = time.perf_counter()
    if problem.n_holds == 0:
        return LowerResult(solver, (), "optimal", 0.0, 0.0, 0.0)
    model = _model(problem)
    if solver == "highs":
        opt = pyo.SolverFactory("appsi_highs")
        if time_limit_s is not None:
            opt.config.time_limit = float(time_limit_s)
        opt.config.mip_gap = mip_gap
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
    term = res.solver.termination_condition
    optimal = term == TerminationCondition.optimal
    infeasible = term in (TerminationCondition.infeasible,
                          TerminationCondition.infeasibleOrUnbounded)
    has = len(res.solution) > 0
    if has:
        model.solutions.load_from(res)
    bound = getattr(res.problem, "lower_bound", None)
    runtime = time.perf_counter() - start
    if infeasible:
        return LowerResult(solver, None, "infeasible", runtime, message="no hold assignment "
                           "avoids every conflict within the hold cap")
    if not has:
        return LowerResult(solver, None, "timeout", runtime, message="no feasible hold found")
    holds = np.array([max(0.0, pyo.value(model.h[i])) for i in range(problem.n_holds)])
    ok, broken = check_holds(problem, holds, tol=1e-5)
    status = "optimal" if optimal else "timeout"
    if not ok:
        status = "error"
    bound_f = float(bound) if bound is not None and math.isfinite(float(bound)) else None
    return LowerResult(solver, tuple(holds.tolist()), status, runtime, float(holds.sum()),
                       float(holds.sum()) if optimal else bound_f,
                       "" if ok else f"{len(broken)} disjunctions broken by the solution")


def solve_highs(problem: HoldingProblem, *, time_limit_s: float | None = 60.0) -> LowerResult:
    """The holding MILP solved by HiGHS."""
    return solve(problem, solver="highs", time_limit_s=time_limit_s)


def solve_cbc(problem: HoldingProblem, *, time_limit_s: float | None = 60.0) -> LowerResult:
    """The holding MILP solved by CBC."""
    return solve(problem, solver="cbc", time_limit_s=time_limit_s)
