"""The paper's state-time graph of a schedule (Fig. 2): states and positions every ``dt_s``.

Its :meth:`StateTimeGraph.grid_conflicts` are the conflicts the paper's grid sees (the
``grid_before`` / ``grid_after`` counts of a plan in grid mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mctp.domain.types import within
from mctp.plans.schedule import Schedule

#: States of the paper's state-time graph (Fig. 2), per drone and time step.
GROUND, FLYING, WORKING, HOLDING = 0, 1, 2, 3
STATE_NAMES = ("ground", "flying", "working", "holding")


@dataclass(frozen=True)
class StateTimeGraph:
    """The paper's state-time graph: every drone's state and position at each ``dt_s`` step.

    ``states[u, k]`` is one of :data:`GROUND` (on a station: parked, recharging, landed,
    or holding before take-off), ``FLYING``, ``WORKING`` (at a task, its work time) and
    ``HOLDING`` (at a task after the work); ``positions[u, k]`` is where it is and
    ``waypoints[u, k]`` the task it hovers at (-1 elsewhere).
    """

    uav_ids: tuple[str, ...]
    dt_s: float
    times_s: np.ndarray
    states: np.ndarray
    positions: np.ndarray
    waypoints: np.ndarray

    def grid_conflicts(self, rules) -> list[tuple[str, str, int, str]]:
        """Conflicts at equal steps: ``(uav_a, uav_b, step, rule)``.

        Rule (a): two drones on the same task waypoint at the same step. Rule (b): two
        airborne drones within the separation (:func:`~mctp.domain.types.within`) at
        the same step.
        """
        out = []
        airborne = self.states != GROUND
        n = len(self.uav_ids)
        for i in range(n):
            for j in range(i + 1, n):
                both = airborne[i] & airborne[j]
                close = within(self.positions[i] - self.positions[j], rules)
                same = (self.waypoints[i] >= 0) & (self.waypoints[i] == self.waypoints[j])
                for k in np.flatnonzero(both & same):
                    out.append((self.uav_ids[i], self.uav_ids[j], int(k), "a"))
                for k in np.flatnonzero(both & close & ~same):
                    out.append((self.uav_ids[i], self.uav_ids[j], int(k), "b"))
        return out


def state_time_graph(schedule: Schedule, dt_s: float = 10.0) -> StateTimeGraph:
    """Sample a schedule every ``dt_s`` into the paper's state-time graph."""
    horizon = max((u.end_s for u in schedule.uavs), default=0.0)
    times = np.arange(0.0, horizon + dt_s, dt_s)
    n = len(schedule.uavs)
    states = np.zeros((n, len(times)), dtype=np.int8)
    waypoints = np.full((n, len(times)), -1, dtype=np.int64)
    names: dict[str, int] = {}
    for u_k, u in enumerate(schedule.uavs):
        for k, v in enumerate(u.visits):
            if v.depart_s is not None and k + 1 < len(u.visits):
                flying = (times >= v.depart_s) & (times < u.visits[k + 1].arrive_s)
                states[u_k, flying] = FLYING
            if v.kind == "task" and v.depart_s is not None:
                code = names.setdefault(v.node, len(names))
                work = (times >= v.arrive_s) & (times < v.arrive_s + v.work_s)
                hold = (times >= v.arrive_s + v.work_s) & (times < v.depart_s)
                states[u_k, work] = WORKING
                states[u_k, hold] = HOLDING
                waypoints[u_k, work | hold] = code
    positions = np.stack([u.trajectory.position_at(times) for u in schedule.uavs]) if n else \
        np.zeros((0, len(times), 3))
    return StateTimeGraph(tuple(u.id for u in schedule.uavs), dt_s, times, states, positions,
                          waypoints)
