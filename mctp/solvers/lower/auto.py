"""The lower level with the backend picked per part: HiGHS for sparse parts, CP-SAT for
dense ones.

On parts of a few dozen disjunctions both prove optima quickly, while on dense parts
(hundreds of disjunctions) CP-SAT's propagation and clause learning prove what the big-M
relaxation leaves HiGHS far from (``benchmarks/lower.py`` measures both). Each part that
the registry's by-parts solve (:func:`~mctp.solvers.lower.by_parts.solve_by_parts`) hands
over goes to CP-SAT when it has at least ``dense_disjunctions`` disjunctions, else to
HiGHS; row generation is the same as for either alone.
"""

from __future__ import annotations

from dataclasses import dataclass

from mctp.errors import InputError
from mctp.models.lower import HoldingProblem
from mctp.solvers.lower import cpsat, pyomo_milp
from mctp.solvers.results import Result
from mctp.solvers.stop import StoppingCriterion


@dataclass(frozen=True)
class AutoConfig:
    """``dense_disjunctions``: parts with at least this many disjunctions go to CP-SAT."""

    dense_disjunctions: int = 150

    def __post_init__(self) -> None:
        if not (isinstance(self.dense_disjunctions, int) and self.dense_disjunctions >= 0):
            raise InputError("parameter 'dense_disjunctions' must be an integer >= 0, got "
                             f"{self.dense_disjunctions!r}")


def solve_one(problem: HoldingProblem, config: AutoConfig | None = None, *, seed: int = 0,
              stop: StoppingCriterion | None = None, incumbent=None) -> Result:
    """One part: CP-SAT when dense, HiGHS otherwise (see the module notes); ``incumbent``
    goes to either."""
    config = config or AutoConfig()
    if problem.n_disjunctions >= config.dense_disjunctions:
        return cpsat.solve_one(problem, None, seed=seed, stop=stop, incumbent=incumbent)
    return pyomo_milp.solve_highs(problem, None, seed=seed, stop=stop, incumbent=incumbent)
