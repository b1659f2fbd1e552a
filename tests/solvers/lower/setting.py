"""What the lower-level tests build from a scenario: its upper problem, terminal points and
leg-pair cache."""

from __future__ import annotations

import numpy as np

from mctp.geometry.conflicts import ForbiddenOffsetCache
from mctp.models.upper import AllocationProblem


def holding_inputs(scenario, flight_data):
    """``(problem, terminal xyz, forbidden-offset cache)`` of ``scenario`` on ``flight_data``."""
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    return problem, xyz, cache
