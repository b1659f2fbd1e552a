"""The whole pipeline: geometry, the upper level with the lower level in its loop, a plan.

``solve(scenario, upper=..., lower=...)`` runs the stages in turn: the flight data
(:mod:`mctp.pipeline.geometry`), the problems on them (:mod:`mctp.pipeline.problems`),
the upper level's search with the lower level in its loop (:mod:`mctp.pipeline.search`:
the paper's bilevel loop, section 4.2, for an upper backend that holds in its search),
and the final plan deconflicted by ``lower`` (:mod:`mctp.pipeline.deconflict`), whose
objective block is the evaluator's verdict with the holds counted and whose stats say
how it was made (:mod:`mctp.pipeline.records`). ``lower="none"`` skips the lower level.

In grid mode (``scenario.conflicts.mode == "grid"``, the paper's reproduction mode)
the lower level sees the 10 s state-time graph; the schedule reports the exact
(continuous) conflicts before and after as always, and the grid's own count beside them.
A solver that finds nothing raises :class:`~mctp.errors.SolverError`.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor

from mctp.geometry.legs.flight_data import FlightData
from mctp.pipeline.deconflict import LoopAnswer, deconflict
from mctp.pipeline.geometry import scenario_geometry
from mctp.pipeline.kernels import LOOP_KERNELS
from mctp.pipeline.levels import Lower, Stop, Upper
from mctp.pipeline.problems import problems_for
from mctp.pipeline.records import Made, loop_stats, search_stats, stamped
from mctp.pipeline.search import search
from mctp.pipeline.warmup import wait_for_warm_up
from mctp.plans.schedule import Schedule
from mctp.scenario.fingerprint import fingerprint_parts
from mctp.solvers.registry import LOWER_BACKENDS, UPPER_BACKENDS
from mctp.support.kernel_loading import load_later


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
    upper_level = Upper.named(upper, params, progress)
    lower_level = Lower.named(lower, loop_lower)
    stop = Stop(time_limit_s, lower_time_limit_s)
    parts = _fingerprint_in_background(scenario)
    # the search's kernels load from numba's cache while the geometry's workers run
    load_later(solve_modules(upper, lower_level.loop_name))
    geometry = scenario_geometry(scenario, flight_data, progress, use_cache=cache)
    problems = problems_for(scenario, geometry.flight_data)
    # a first run's kernels compile before the search's time starts
    waited = None if time_limit_s is None else wait_for_warm_up()
    found = search(problems, upper_level, lower_level, stop, seed)
    plan = found.result.plan
    stats = search_stats(found, geometry, waited)
    # sparse flight data: the final plan is scored on built legs
    problems, started = problems.on_built_legs(plan)
    stats.update(legs_built=problems.flight_data.legs_built, final_legs_estimated=started)
    if found.oracle is not None:
        stats["loop"] = loop_stats(found.oracle, lower_level.loop_name)
    done = deconflict(problems, plan, lower_level, stop.final_lower_s,
                      LoopAnswer.of(found.oracle, plan))
    return stamped(scenario, done, Made(upper, lower, seed, stats, parts))


def _fingerprint_in_background(scenario) -> Future:
    """:func:`~mctp.scenario.fingerprint.fingerprint_parts` of ``scenario`` on a thread of its own.

    The city's hash (shapely's snapping of every footprint, most of it outside the GIL)
    is only needed by the plan at the end; hashed while the upper level searches, mostly
    on one core, it costs the solve next to no wall time.
    """
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mctp-fingerprint")
    parts = pool.submit(fingerprint_parts, scenario)
    pool.shutdown(wait=False)  # the thread ends with its one task
    return parts
