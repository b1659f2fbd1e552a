"""A scenario's geometry: its network and flight data, with the errors in its own terms.

The geometry builds on a :class:`~mctp.geometry.legs.site.Site` (the scenario's
:attr:`~mctp.scenario.definition.Scenario.site`) and words its input errors without the
scenario file; the functions here check the scenario's terminals against its city first
and name the scenario file and its entries in the errors (:func:`scenario_worded`).
:func:`scenario_geometry` is the preamble of every pipeline command: the flight data from
the caller, the geometry cache or built here, and how long that took.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

from mctp.errors import InputError
from mctp.geometry.legs import flight_data as legs
from mctp.geometry.legs.flight_data import FlightData
from mctp.geometry.legs.geometry_cache import cached_flight_data
from mctp.geometry.legs.site import UnreachableError, UnservableError
from mctp.geometry.network import control_network
from mctp.geometry.network.control_network import ControlNetwork


@contextmanager
def scenario_worded(scenario):
    """Raise the geometry's input errors about terminals as :class:`~mctp.errors.InputError`
    naming ``scenario``'s file (and the task's entry in it)."""
    try:
        yield
    except UnreachableError as error:
        raise InputError(f"{scenario.source}: {error}") from None
    except UnservableError as error:
        raise InputError(f"{scenario.source}: tasks[{error.task}] (id '{error.task_id}'): "
                         f"{error.reason}") from None


def _check_terminals(scenario, network: ControlNetwork | None) -> None:
    """Check ``scenario``'s terminals against its city when the network is still to be
    built (a given network was built on checked terminals)."""
    if network is None:
        scenario.check_against_city()


def network_for(scenario, progress: bool = False) -> ControlNetwork:
    """The control network of a :class:`mctp.scenario.definition.Scenario`.

    A terminal inside a building, within its safety margin or out of bounds is refused
    first in the scenario's own terms (``scenario.toml: tasks[0] (id 'i1'): ...``).
    """
    _check_terminals(scenario, None)
    return control_network.network_for(scenario.site, progress=progress)


def flight_data_for(scenario, network: ControlNetwork | None = None, progress: bool = False,
                    nearest: int | None | str = "auto", workers: int | None = None,
                    station_nearest: int | None | str = "auto") -> FlightData:
    """:meth:`FlightData.compute` of ``scenario`` (its network built when ``None``, after
    :func:`network_for`'s check), its errors in the scenario's terms."""
    _check_terminals(scenario, network)
    with scenario_worded(scenario):
        return FlightData.compute(scenario.site, network, progress=progress, nearest=nearest,
                                  workers=workers, station_nearest=station_nearest)


def lazy_flight_data_for(scenario, network: ControlNetwork | None = None,
                         progress: bool = False, pairs: list[tuple[int, int]] | None = None
                         ) -> FlightData:
    """:meth:`FlightData.lazy` of ``scenario``, as :func:`flight_data_for`."""
    _check_terminals(scenario, network)
    with scenario_worded(scenario):
        return FlightData.lazy(scenario.site, network, progress=progress, pairs=pairs)


def cached_flight_data_for(scenario, progress: bool = False, use_cache: bool = True,
                           nearest: int | None | str = "auto", workers: int | None = None,
                           station_nearest: int | None | str = "auto"
                           ) -> tuple[FlightData, dict]:
    """:func:`~mctp.geometry.legs.geometry_cache.cached_flight_data` of ``scenario``, as
    :func:`flight_data_for`."""
    with scenario_worded(scenario):
        return cached_flight_data(scenario.site, progress=progress, use_cache=use_cache,
                                  nearest=nearest, workers=workers,
                                  station_nearest=station_nearest,
                                  check=scenario.check_against_city)


def check_servable(scenario, data: FlightData) -> None:
    """:func:`mctp.geometry.legs.flight_data.check_servable` in the scenario's terms."""
    with scenario_worded(scenario):
        legs.check_servable(scenario.site, data)


@dataclass(frozen=True)
class Geometry:
    """A scenario's flight data and how they were obtained.

    Parameters
    ----------
    flight_data
        The flight data.
    seconds
        Wall time of obtaining them.
    info
        :func:`~mctp.geometry.legs.geometry_cache.cached_flight_data`'s ``info``, ``None``
        when the caller gave the flight data.
    """

    flight_data: FlightData = field(repr=False)
    seconds: float
    info: dict | None = None

    @property
    def cache_stats(self) -> dict:
        """``geometry_cache`` (``"given"``, ``"hit"``, ``"miss"``, ``"off"``) and, when
        they were not given, the network's, the routes' and the legs' seconds."""
        if self.info is None:
            return {"geometry_cache": "given"}
        return {"geometry_cache": self.info["cache"], "network_s": self.info.get("network_s"),
                "routes_s": self.info.get("routes_s"), "legs_s": self.info.get("legs_s")}


def scenario_geometry(scenario, flight_data: FlightData | None = None, progress: bool = False,
                      use_cache: bool = False) -> Geometry:
    """The :class:`Geometry` of ``scenario``: ``flight_data`` when given, else those of
    the geometry cache (:mod:`mctp.geometry.legs.geometry_cache`; ``use_cache``: read and
    write it), built here on a miss.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    flight_data
        Precomputed flight data of this scenario.
    progress
        Show progress bars while building.
    use_cache
        Read and write the network and legs in the geometry cache.
    """
    t0 = time.perf_counter()
    info = None
    if flight_data is None:
        flight_data, info = cached_flight_data_for(scenario, progress=progress,
                                                   use_cache=use_cache)
    return Geometry(flight_data, time.perf_counter() - t0, info)
