"""Re-solve the lower level for a plan's routes (``mctp hold``)."""

from __future__ import annotations

from mctp.geometry.legs.flight_data import FlightData
from mctp.pipeline.deconflict import deconflict
from mctp.pipeline.geometry import scenario_geometry
from mctp.pipeline.levels import Lower
from mctp.pipeline.problems import problems_for
from mctp.pipeline.records import Made, stamped
from mctp.plans.schedule import Schedule, allocation_plan, solver_records
from mctp.solvers.registry import get_lower


def hold(scenario, schedule: Schedule, lower: str, time_limit_s: float | None = None,
         flight_data: FlightData | None = None, progress: bool = False,
         cache: bool = False) -> Schedule:
    """Re-solve the lower level for a plan's routes, discarding its holds.

    Parameters
    ----------
    scenario
        The scenario the plan was made for.
    schedule
        The plan (its routes are kept; its holds and timings are recomputed).
    lower
        Lower backend name.
    time_limit_s
        Limit of the lower solve (default: the backend's registry default, 60 s).
    flight_data
        Precomputed flight data of this scenario (else computed here, as
        :func:`mctp.pipeline.bilevel.solve` does, so that the scores match those of the
        plan's own solve).
    progress
        Show progress bars while building the geometry.
    cache
        Use the geometry cache, as in :func:`mctp.pipeline.bilevel.solve`.
    """
    final = Lower(lower, get_lower(lower).load())
    geometry = scenario_geometry(scenario, flight_data, progress, use_cache=cache)
    problems = problems_for(scenario, geometry.flight_data)
    plan = allocation_plan(schedule, problems.problem)
    # sparse flight data: the plan is scored on built legs
    problems, _ = problems.on_built_legs(plan)
    upper_record, _ = solver_records(schedule.stats)
    stats = {"upper": upper_record, "geometry_s": round(geometry.seconds, 3),
             "held_from": schedule.lower}
    done = deconflict(problems, plan, final, time_limit_s)
    return stamped(scenario, done, Made(schedule.upper, lower, schedule.seed, stats))
