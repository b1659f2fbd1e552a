"""What the geometry builds on: a city, its terminals and the drone, with the settings.

:class:`Site` is the geometry's own frozen input (a scenario makes one:
:attr:`mctp.scenario.definition.Scenario.site`). The geometry's input errors about
terminals are worded in its own terms (:class:`UnreachableError`,
:class:`UnservableError`) and carry what a caller needs to word them in its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mctp.domain.types import FlightDataSettings, NetworkSettings, UavModel
from mctp.errors import InputError
from mctp.geometry.city.buildings import City
from mctp.geometry.flight.kinematics import KinematicLimits


@dataclass(frozen=True, eq=False)
class Site:
    """A city, its terminals (stations first, then tasks) and the drone.

    Parameters
    ----------
    city
        The buildings.
    terminal_ids
        Terminal ids, stations first.
    terminal_xyz
        ``(t, 3)`` terminal positions.
    n_stations
        How many of the terminals are stations.
    work_s
        Work time at each task (its terminal ``n_stations + k``).
    uav
        The drone (its kinematic limits and endurance).
    network
        Control network settings.
    flight_data
        Sparse flight data settings.
    """

    city: City = field(repr=False)
    terminal_ids: tuple[str, ...]
    terminal_xyz: np.ndarray = field(repr=False)
    n_stations: int
    work_s: np.ndarray = field(repr=False)
    uav: UavModel = field(default_factory=UavModel)
    network: NetworkSettings = field(default_factory=NetworkSettings)
    flight_data: FlightDataSettings = field(default_factory=FlightDataSettings)

    def __post_init__(self) -> None:
        if len(self.terminal_xyz) != len(self.terminal_ids) or \
                len(self.work_s) != len(self.terminal_ids) - self.n_stations:
            raise ValueError(f"site: {len(self.terminal_ids)} terminal ids, "
                             f"{len(self.terminal_xyz)} positions, {self.n_stations} stations "
                             f"and {len(self.work_s)} work times do not match")

    @property
    def n_tasks(self) -> int:
        """How many of the terminals are tasks."""
        return len(self.terminal_ids) - self.n_stations

    @property
    def limits(self) -> KinematicLimits:
        """The drone's kinematic limits."""
        return KinematicLimits.from_uav(self.uav)


class UnreachableError(InputError):
    """A terminal cannot reach another on the control network (the message names both;
    a caller prefixes where the terminals come from)."""


def unreachable(source: str, target: str) -> UnreachableError:
    """The :class:`UnreachableError` of the terminals ``source`` and ``target`` (ids)."""
    return UnreachableError(f"no collision-free route from '{source}' to '{target}' on the "
                            f"control network (is one of them boxed in?)")


class UnservableError(InputError):
    """A task that no drone can serve in one sortie from and back to any station.

    Parameters
    ----------
    task
        The task's index among the tasks.
    task_id
        Its id.
    reason
        Why, in numbers (the endurance and the round trip it needs).
    """

    def __init__(self, task: int, task_id: str, reason: str) -> None:
        super().__init__(f"task '{task_id}': {reason}")
        self.task, self.task_id, self.reason = task, task_id, reason
