"""What a plan records of its making: its ``stats`` and the header of its plan file.

The schedule's ``stats`` hold the two levels' :class:`~mctp.solvers.results.Result`
records (``stats["upper"]``, ``stats["lower"]``: termination, solution status, status,
objective, bound, gap, runtime, iterations, history, extras), the loop's counts
(``stats["loop"]``), ``geometry_s`` and the evaluator's verdict (``feasible``,
``violations``).
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Future
from dataclasses import dataclass, field

from mctp.pipeline.deconflict import Deconflicted
from mctp.pipeline.geometry import Geometry
from mctp.pipeline.oracle import HoldOracle
from mctp.pipeline.search import Search
from mctp.plans.schedule import Schedule
from mctp.scenario.fingerprint import combine, fingerprint_parts

#: Rows of the upper level's convergence history kept in a plan file.
HISTORY_ROWS = 200


@dataclass(frozen=True)
class Made:
    """How a plan was made: what its plan file's header names.

    Parameters
    ----------
    upper, lower
        The backends' names.
    seed
        The seed of the randomised backends.
    stats
        The stats gathered before the final lower solve.
    parts
        The scenario's fingerprint parts under way (else computed when stamped).
    """

    upper: str
    lower: str
    seed: object
    stats: dict = field(repr=False)
    parts: Future | None = field(default=None, repr=False)


def search_stats(found: Search, geometry: Geometry, warm_up_wait_s: float | None) -> dict:
    """The upper level's record, the geometry's seconds and source, the seconds waited
    for the kernels' warm-up (``None``: not waited for) and the search's seconds."""
    waited = {} if warm_up_wait_s is None else {"warm_up_wait_s": round(warm_up_wait_s, 3)}
    return {"upper": found.result.to_record(HISTORY_ROWS),
            "geometry_s": round(geometry.seconds, 3), **geometry.cache_stats, **waited,
            "upper_s": round(found.seconds, 3)}


def loop_stats(oracle: HoldOracle, loop_name: str) -> dict:
    """The hold loop's counts (``stats["loop"]``)."""
    return {"lower": loop_name, "plans": len(oracle.memo), "screened": oracle.screened,
            "settled": oracle.settled, "solves": oracle.solves,
            "wall_stops": oracle.wall_stops, "seconds": round(oracle.seconds, 3)}


def stamped(scenario, done: Deconflicted, made: Made) -> Schedule:
    """The deconflicted schedule with its plan file's header: the scenario's name and
    fingerprint, the backends, the seed, the objective, the conflicts and the stats."""
    parts = fingerprint_parts(scenario) if made.parts is None else made.parts.result()
    rules = scenario.conflicts
    return dataclasses.replace(
        done.schedule, scenario=scenario.name, scenario_fingerprint=combine(parts),
        scenario_parts=parts, upper=made.upper, lower=made.lower, seed=made.seed,
        objective=done.evaluation.as_dict(), conflicts=done.conflicts,
        georef=scenario.city.georef,
        stats={**made.stats, **done.stats, "time_buffer_s": float(rules.time_buffer_s),
               "feasible": done.evaluation.feasible,
               "violations": list(done.evaluation.violations)})
