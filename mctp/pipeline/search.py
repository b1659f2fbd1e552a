"""Problems -> plan: the upper level's search, with the lower level in its loop.

For an upper backend whose registry entry has ``holds_in_search`` (``deap``) and a
lower backend in the loop, the best individuals of every generation are deconflicted by
the lower level (:func:`mctp.pipeline.oracle.loop_oracle`) and their holding time joins
the fitness as f4, with the longer makespan in f3 (the paper's section 4.2); the other
upper backends search on hold-free F.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from mctp.errors import SolverError
from mctp.pipeline.levels import Lower, Stop, Upper
from mctp.pipeline.oracle import HoldOracle, loop_oracle
from mctp.pipeline.problems import Problems
from mctp.solvers.results import Result


@dataclass(frozen=True)
class Search:
    """The upper level's answer.

    Parameters
    ----------
    result
        The upper backend's :class:`~mctp.solvers.results.Result` (with a plan).
    seconds
        Wall time of the search.
    oracle
        The hold loop's :class:`~mctp.pipeline.oracle.HoldOracle`, ``None`` without one.
    """

    result: Result = field(repr=False)
    seconds: float
    oracle: HoldOracle | None = field(default=None, repr=False)


def search(problems: Problems, upper: Upper, lower: Lower, stop: Stop, seed) -> Search:
    """Solve the upper level of ``problems`` with ``upper`` (the hold loop's lower level:
    ``lower.loop``) until ``stop.time_limit_s``, seeded with ``seed``.

    Raises
    ------
    SolverError
        When the upper level finds no plan.
    """
    extra = {}
    oracle = None
    if lower.loop is not None and upper.holds_in_search:
        deadline = None if stop.time_limit_s is None \
            else time.perf_counter() + stop.time_limit_s
        oracle = loop_oracle(problems, lower, deadline)
        extra["hold_oracle"] = oracle
    t0 = time.perf_counter()
    result = upper.run(problems.problem, seed=seed, time_limit_s=stop.time_limit_s,
                       params=upper.params, progress=upper.progress, **extra)
    seconds = time.perf_counter() - t0
    if result.plan is None or result.evaluation is None:
        raise SolverError(f"upper solver '{upper.name}' found no plan ({result.status}: "
                          f"{result.message})")
    return Search(result, seconds, oracle)
