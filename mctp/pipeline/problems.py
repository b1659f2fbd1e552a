"""Flight data -> problems: what the two levels solve on a scenario's flight data."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mctp.domain.types import ConflictRules
from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
from mctp.geometry.legs.flight_data import FlightData
from mctp.models.upper import AllocationPlan, AllocationProblem
from mctp.pipeline.built_legs import on_built_legs


@dataclass(frozen=True, eq=False)
class Problems:
    """The upper level and what the lower level's holding problems are built from.

    Parameters
    ----------
    problem
        The upper level (its matrices are ``flight_data``'s).
    flight_data
        The flight data, possibly sparse.
    legs
        Forbidden-offset cache over the flight data's legs (the hold loop's and the
        final solve's legs are computed once).
    terminal_xyz
        Terminal positions.
    rules
        The scenario's conflict rules (their ``mode`` picks exact or grid).
    """

    problem: AllocationProblem
    flight_data: FlightData
    legs: ForbiddenOffsetCache
    terminal_xyz: np.ndarray
    rules: ConflictRules

    def on_built_legs(self, plan: AllocationPlan) -> tuple[Problems, int]:
        """These problems with every leg of ``plan`` built
        (:func:`mctp.pipeline.built_legs.on_built_legs`), and how many of the plan's
        distinct legs were estimates."""
        problem, flight_data, started = on_built_legs(self.problem, plan, self.flight_data)
        return replace(self, problem=problem, flight_data=flight_data), started

    def leg(self, k: int, j: int):
        """The trajectory of the leg from terminal ``k`` to ``j``."""
        return self.legs.leg((k, j))


def problems_for(scenario, flight_data: FlightData) -> Problems:
    """The :class:`Problems` of ``scenario`` on its ``flight_data``."""
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    # the legs of a plan's built copy of the flight data are the same trajectories
    legs = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    return Problems(problem, flight_data, legs, xyz, scenario.conflicts)
