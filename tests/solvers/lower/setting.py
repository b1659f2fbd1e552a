"""What the lower-level tests build from a scenario: its upper problem, terminal points and
leg-pair cache."""

from __future__ import annotations

import numpy as np

from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
from mctp.models.upper import AllocationProblem


def holding_inputs(scenario, flight_data):
    """``(problem, terminal xyz, forbidden-offset cache)`` of ``scenario`` on ``flight_data``."""
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    return problem, xyz, cache


def separated_setting(virtual_scenario, virtual_flight_data, separation_m: float = 40.0):
    """Paper-virtual at a wider separation (more conflicts): ``(scenario, problem, terminal
    xyz, cache, flight data)``."""
    import dataclasses

    scenario = dataclasses.replace(virtual_scenario, conflicts=dataclasses.replace(
        virtual_scenario.conflicts, separation_m=separation_m))
    problem, xyz, cache = holding_inputs(scenario, virtual_flight_data)
    return scenario, problem, xyz, cache, virtual_flight_data
