"""A plan's legs on built trajectories: the re-evaluation that sparse flight data needs.

Sparse flight data (:meth:`mctp.geometry.legs.flight_data.FlightData.compute`) estimates the
matrix entries of legs that are unlikely to matter. When a plan uses such a leg, the
leg is built, its entries are replaced by the built values and the plan is re-scored
with :func:`mctp.models.upper.evaluate`, so that the reported objective is what the
plan's own trajectories add up to (what :mod:`mctp.plans.validate` recomputes).
"""

from __future__ import annotations

import dataclasses

from mctp.models.upper import AllocationPlan, AllocationProblem


def plan_legs(plan: AllocationPlan) -> list[tuple[int, int]]:
    """The ``(from, to)`` terminal pairs that ``plan``'s drones fly, in route order."""
    legs = []
    for route in plan.routes:
        nodes = [route.start, *route.stops, route.end]
        legs += [(a, b) for a, b in zip(nodes[:-1], nodes[1:], strict=True) if a != b]
    return legs


def on_built_legs(problem: AllocationProblem, plan: AllocationPlan, flight_data
                  ) -> tuple[AllocationProblem, object, int]:
    """The problem and flight data with every leg of ``plan`` built.

    Parameters
    ----------
    problem
        The upper level the plan was found on (its matrices are ``flight_data``'s).
    plan
        The plan.
    flight_data
        A :class:`~mctp.geometry.legs.flight_data.FlightData`, possibly sparse.

    Returns
    -------
    problem, flight_data, started_estimated
        The upper level on the updated matrices (every other setting kept), the updated
        flight data, and how many of the plan's distinct legs were estimates.
    """
    legs = set(plan_legs(plan))
    started = sum(1 for k, j in legs if flight_data.is_estimated(k, j))
    if not started:
        return problem, flight_data, 0
    built = flight_data.with_built(legs)
    problem = dataclasses.replace(problem, distance_m=built.distance_m, time_s=built.time_s)
    return problem, built, started
