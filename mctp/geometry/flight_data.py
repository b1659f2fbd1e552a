"""Flight data between a scenario's terminals: matrices and leg trajectories.

For terminals ``0 .. t-1`` (stations first, then tasks) this holds the distance and time
matrices that the upper level consumes and ``leg(k, j)``, the smoothed time-optimal
:class:`~mctp.geometry.trajectory.Trajectory` from terminal ``k`` to terminal ``j``
(times from its own departure). :meth:`FlightData.compute` builds every leg in bulk
and fills the matrices from the legs' own durations and lengths, so plans and
trajectories always agree; :meth:`FlightData.lazy` fills the matrices from the network
routes (a lower bound) and builds legs only when asked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mctp.errors import InputError
from mctp.geometry.city import City
from mctp.geometry.kinematics import KinematicLimits
from mctp.geometry.network import ControlNetwork, network_for
from mctp.geometry.routing import RouteRefiner, RouteTable, best_route
from mctp.geometry.trajectory import Trajectory, time_optimal_trajectory
from mctp.progress import progress_steps


@dataclass(frozen=True)
class FlightData:
    """Distance and time matrices between terminals, and their leg trajectories.

    Parameters
    ----------
    terminal_ids
        Terminal ids; row and column ``k`` of the matrices is terminal ``k``.
    distance_m, time_s
        ``(t, t)`` flight distance and flight time of each leg (0 on the diagonal).
    route_time_s
        ``(t, t)`` shortest route time on the network, the speed-limit lower bound.
    routes, city, limits
        What legs are built from.
    refiner
        Refines the network routes into the polylines legs follow
        (:func:`mctp.geometry.routing.best_route`); ``None``: relevelling only.
    """

    terminal_ids: tuple[str, ...]
    distance_m: np.ndarray
    time_s: np.ndarray
    route_time_s: np.ndarray
    routes: RouteTable = field(repr=False)
    city: City = field(repr=False)
    limits: KinematicLimits = field(repr=False)
    compute_s: float = 0.0
    _legs: dict = field(default_factory=dict, repr=False, compare=False)
    routes_xyz: dict = field(default_factory=dict, repr=False, compare=False)
    refiner: RouteRefiner | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("distance_m", "time_s", "route_time_s"):
            getattr(self, name).setflags(write=False)

    @property
    def n_terminals(self) -> int:
        """Number of terminals."""
        return len(self.terminal_ids)

    def index(self, terminal: int | str) -> int:
        """Index of a terminal given by index or id."""
        if isinstance(terminal, str):
            try:
                return self.terminal_ids.index(terminal)
            except ValueError:
                raise InputError(f"unknown terminal '{terminal}'") from None
        return int(terminal)

    def route_xyz(self, k: int | str, j: int | str) -> np.ndarray:
        """The route from terminal ``k`` to ``j`` as an (m, 3) polyline (relevelled)."""
        k, j = self.index(k), self.index(j)
        if (k, j) not in self.routes_xyz:
            self.routes_xyz[(k, j)] = best_route(self.routes, k, j, self._segments_clear,
                                                 self.limits, self.refiner)[0]
        return self.routes_xyz[(k, j)]

    def _is_clear(self, points: np.ndarray) -> bool:
        return self.city.polyline_clear(points, self.routes.network.margin_m)

    def _segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.city.segments_clear(a, b, self.routes.network.margin_m)

    def leg(self, k: int | str, j: int | str) -> Trajectory:
        """The trajectory from terminal ``k`` to terminal ``j``, built once and cached."""
        k, j = self.index(k), self.index(j)
        key = (k, j)
        if key not in self._legs:
            self._legs[key] = time_optimal_trajectory(self.route_xyz(k, j), self._is_clear,
                                                      self.limits)
        return self._legs[key]

    @classmethod
    def compute(cls, scenario, network: ControlNetwork | None = None,
                progress: bool = False) -> FlightData:
        """Build every leg of ``scenario`` and the matrices from them.

        Raises
        ------
        InputError
            When a terminal cannot be reached from another on the network, or a task
            cannot be served within the endurance from any station.
        """
        start = time.perf_counter()
        data = cls.lazy(scenario, network, progress=progress)
        t = data.n_terminals
        distance = np.zeros((t, t))
        times = np.zeros((t, t))
        pairs = [(k, j) for k in range(t) for j in range(t) if k != j]
        for k, j in progress_steps(pairs, "building leg trajectories", enabled=progress):
            leg = data.leg(k, j)
            distance[k, j] = leg.length_m
            times[k, j] = leg.duration_s
        out = cls(data.terminal_ids, distance, times, data.route_time_s, data.routes, data.city,
                  data.limits, time.perf_counter() - start, data._legs, data.routes_xyz,
                  data.refiner)
        check_servable(scenario, out)
        return out

    @classmethod
    def lazy(cls, scenario, network: ControlNetwork | None = None,
             progress: bool = False, pairs: list[tuple[int, int]] | None = None
             ) -> FlightData:
        """Route every terminal pair now (or only ``pairs``, e.g. for one leg); build leg
        trajectories only when asked."""
        start = time.perf_counter()
        network = network if network is not None else network_for(scenario, progress=progress)
        if network.terminal_ids != scenario.terminal_ids:
            raise InputError("network: its terminals differ from the scenario's; rebuild it")
        routes = RouteTable.compute(network, alternatives=True)
        route_time = np.array(routes.terminal_time_s)
        if pairs is None:
            pairs = [(k, j) for k in range(network.n_terminals)
                     for j in range(network.n_terminals) if k != j]
        _check_reachable(scenario, route_time, pairs)
        limits = KinematicLimits.from_uav(scenario.uav)
        lengths = np.zeros_like(route_time)
        paths: dict = {}
        margin = network.margin_m

        def segments_clear(a, b):
            return scenario.city.segments_clear(a, b, margin)

        refiner = RouteRefiner.for_city(scenario.city, margin, scenario.network.corner_offset_m,
                                        limits)
        for k, j in pairs:
            xyz, route_time[k, j] = best_route(routes, k, j, segments_clear, limits, refiner)
            paths[(k, j)] = xyz
            lengths[k, j] = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
        return cls(scenario.terminal_ids, lengths, route_time.copy(), route_time, routes,
                   scenario.city, limits, time.perf_counter() - start, routes_xyz=paths,
                   refiner=refiner)


def _check_reachable(scenario, route_time: np.ndarray, pairs: list[tuple[int, int]]) -> None:
    """Raise when a terminal of ``pairs`` cannot reach the other on the network."""
    for k, j in pairs:
        if np.isfinite(route_time[k, j]):
            continue
        ids = scenario.terminal_ids
        raise InputError(f"{scenario.source}: no collision-free route from '{ids[k]}' to "
                         f"'{ids[j]}' on the control network (is one of them boxed in?)")


def check_servable(scenario, data: FlightData) -> None:
    """Raise when a task cannot be served in one sortie from and back to any station."""
    n_s = len(scenario.stations)
    out_t = data.time_s[:n_s, n_s:].min(axis=0)
    back_t = data.time_s[n_s:, :n_s].min(axis=1)
    endurance = scenario.uav.endurance_s
    for k, task in enumerate(scenario.tasks):
        need = out_t[k] + task.work_s + back_t[k]
        if need > endurance:
            raise InputError(
                f"{scenario.source}: tasks[{k}] (id '{task.id}'): no drone can serve it within "
                f"endurance_s = {endurance:g} s; the best round trip from a station needs "
                f"{need:.1f} s")


def flight_summary(data: FlightData) -> dict:
    """Counts and min / mean / max of the legs' times and distances (``mctp flight-data``)."""
    off = ~np.eye(data.n_terminals, dtype=bool)
    return {"terminals": data.n_terminals, "legs": int(off.sum()),
            "time_s": {"min": round(float(data.time_s[off].min()), 2),
                       "mean": round(float(data.time_s[off].mean()), 2),
                       "max": round(float(data.time_s[off].max()), 2)},
            "distance_m": {"min": round(float(data.distance_m[off].min()), 1),
                           "mean": round(float(data.distance_m[off].mean()), 1),
                           "max": round(float(data.distance_m[off].max()), 1)},
            "compute_s": round(data.compute_s, 3)}
