"""The geometry preamble of every pipeline command: a scenario's flight data, from the
caller, the geometry cache or built here, and how long that took."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from mctp.geometry.legs.flight_data import FlightData
from mctp.geometry.legs.geometry_cache import cached_flight_data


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
        flight_data, info = cached_flight_data(scenario, progress=progress, use_cache=use_cache)
    return Geometry(flight_data, time.perf_counter() - t0, info)
