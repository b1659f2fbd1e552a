"""The paper's state-time graph of a plan, and its grid conflicts."""

from __future__ import annotations

import numpy as np

from mctp.geometry.flight.trajectory import Trajectory
from mctp.plans.schedule import Schedule, UavSchedule, Visit
from mctp.plans.state_time import FLYING, GROUND, HOLDING, WORKING, state_time_graph
from mctp.scenario.definition import ConflictRules


def _uav(uid: str, y: float, hold: float, task: str = "i") -> UavSchedule:
    """A drone flying 0 -> 300 m along x at 15 m/s, working 30 s and holding at the task."""
    t_arrive = 20.0
    visits = (Visit("s", "station", 0.0, 0.0, 0.0, 0.0),
              Visit(task, "task", t_arrive, 30.0, hold, t_arrive + 30.0 + hold),
              Visit("e", "station", t_arrive + 30.0 + hold + 20.0, 0.0, 0.0, None))
    end = visits[-1].arrive_s
    traj = Trajectory(np.array([0.0, t_arrive, t_arrive + 30 + hold, end]),
                      np.array([[0, y, 50], [300, y, 50], [300, y, 50], [600, y, 50]], float))
    return UavSchedule(uid, visits, traj)


def test_states_by_step():
    """Flying, working and holding fall on the right steps."""
    schedule = Schedule("t", "x", "none", 0, {}, {}, (_uav("u1", 0.0, 20.0),))
    graph = state_time_graph(schedule, dt_s=10.0)
    assert graph.states[0].tolist()[:9] == [FLYING, FLYING, WORKING, WORKING, WORKING, HOLDING,
                                            HOLDING, FLYING, FLYING]
    assert graph.states[0, -1] == GROUND


def test_grid_conflicts_rules_a_and_b():
    """Two drones 5 m apart conflict by rule b; the same waypoint by rule a."""
    schedule = Schedule("t", "x", "none", 0, {}, {}, (_uav("u1", 0.0, 0.0), _uav("u2", 5.0, 0.0)))
    rules = ConflictRules(separation_m=20.0)
    found = state_time_graph(schedule, 10.0).grid_conflicts(rules)
    assert {r for *_, r in found} == {"a", "b"}
    far = Schedule("t", "x", "none", 0, {}, {}, (_uav("u1", 0.0, 0.0), _uav("u2", 500.0, 0.0, "j")))
    assert state_time_graph(far, 10.0).grid_conflicts(rules) == []
