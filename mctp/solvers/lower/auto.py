"""The lower level with the backend picked per part: HiGHS for sparse parts, CP-SAT for
dense ones.

Measured on this machine (``benchmarks/lower.py``): on parts of a few dozen disjunctions
both prove optima in well under a second, while on dense parts (hundreds of disjunctions
open after the MILP's windows) CP-SAT's propagation and clause learning prove what the
big-M relaxation leaves HiGHS far from (the dense random case: CP-SAT optimal, HiGHS at a
gap after 60 s). Each part of :func:`~mctp.models.lower.solve_components` with at least
:data:`DENSE_DISJUNCTIONS` disjunctions goes to CP-SAT, the others to HiGHS; row
generation is the same as for either alone.
"""

from __future__ import annotations

from mctp.models.lower import HoldingProblem, solve_components
from mctp.solvers.lower import cpsat, pyomo_milp
from mctp.solvers.results import LowerResult

#: Parts with at least this many disjunctions go to CP-SAT.
DENSE_DISJUNCTIONS = 150


def solve(problem: HoldingProblem, *, time_limit_s: float | None = 60.0) -> LowerResult:
    """Solve the holding problem by parts, each with HiGHS or CP-SAT by its density."""

    def part(sub: HoldingProblem, limit: float | None) -> LowerResult:
        if sub.n_disjunctions >= DENSE_DISJUNCTIONS:
            return cpsat.solve_part(sub, limit)
        return pyomo_milp.solve_part(sub, "highs", limit)

    return solve_components(problem, part, "auto", time_limit_s)
