"""Priority planning as the guaranteed answer: a drone that must wait long on the ground.

The holding problem below is built by hand (no geometry): drone ``a`` occupies a place
from 0 s to ``WAIT_S``; drone ``b`` (30 holds, one leg of 10 s between each) reaches that
place after its 5th leg and may only do so once ``a`` has left; its sortie endurance
allows 200 s of holds in the air, so ``b`` must wait on the ground before take-off. The
optimum total hold is ``WAIT_S - 50``.
"""

from __future__ import annotations

import numpy as np
import pytest

from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.registry import get_lower

WAIT_S = 100_000.0
N_HOLDS = 30


def long_wait_problem() -> HoldingProblem:
    """Drone ``b`` waits ``WAIT_S - 50`` s on the ground (see the module notes)."""
    const = [0.0, WAIT_S] + [10.0 * j for j in range(N_HOLDS + 1)]
    first = [0, 0] + [0] * (N_HOLDS + 1)
    last = [0, 0] + [min(j + 1, N_HOLDS) for j in range(N_HOLDS + 1)]
    visit, takeoff, landing = 2 + 5, 2, 2 + N_HOLDS
    return HoldingProblem(
        uav_ids=("a", "b"),
        hold_owner=np.array([(1, p) for p in range(-1, N_HOLDS - 1)]),
        event_const=np.array(const), event_first=np.array(first),
        event_last=np.array(last),
        # b before a arrives (never: b is there at 50 s at the earliest), or after a left
        disjunctions=np.array([[visit, 0, 1, visit]]), bounds=np.array([[-5.0, 0.0]]),
        kinds=("hover-hover",), labels=("a / b",), hold_cap_s=1e6, horizon_s=2 * WAIT_S,
        linear=np.array([[landing, takeoff]]), linear_bounds=np.array([500.0]),
        end_events=np.array([1, landing]))


@pytest.mark.parametrize("name", ["greedy", "highs", "cbc", "cpsat"])
def test_a_long_ground_wait_is_found_within_a_tight_limit(name):
    """Every backend, even with a limit too short for its exact solve, returns feasible
    holds (priority planning's, in its own budget, optimal here; or the exact backend's
    incumbent, never better than the optimum)."""
    problem = long_wait_problem()
    limit = 1.0 if name == "greedy" else 1e-3
    result = get_lower(name).solve(problem, time_limit_s=limit)
    assert result.holds_s is not None, result.message
    holds = np.array(result.holds_s)
    assert check_holds(problem, holds, tol=1e-5)[0]
    assert problem.objective(holds) >= WAIT_S - 50.0 - 1e-3
    assert holds[0] >= WAIT_S - 50.0 - 200.0 - 1e-6  # most of it on the ground
    if name == "greedy" or result.message.startswith("time limit reached: priority"):
        assert problem.objective(holds) == pytest.approx(WAIT_S - 50.0, abs=1e-3)
