"""A plan placed on the globe: what every export format writes.

:func:`geo_plan` joins a scenario, its plan and a georeference into a :class:`GeoPlan`:
each drone's trajectory as plan times, absolute times and WGS 84 longitude, latitude and
height above the ground, and the tasks and stations as points. The exporters in this
package only format it.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mctp.errors import InputError
from mctp.geometry.city.georeference import Georef

#: The default absolute time of the plan's t = 0 (``--start``).
DEFAULT_START = "2026-12-16T09:00:00Z"


def parse_start(text: str, option: str = "--start") -> dt.datetime:
    """Read an RFC 3339 / ISO 8601 time (``Z`` or an offset; UTC when none) into UTC."""
    try:
        when = dt.datetime.fromisoformat(text.strip().replace("Z", "+00:00").replace("z",
                                                                                    "+00:00"))
    except ValueError:
        raise InputError(f"{option}: not an RFC 3339 time such as 2026-12-16T09:00:00Z: "
                         f"'{text}'") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.UTC)
    return when.astimezone(dt.UTC)


def rfc3339(start: dt.datetime, t_s) -> list[str]:
    """Absolute UTC times ``start + t_s`` as RFC 3339 strings to the microsecond (``Z``)."""
    base = np.datetime64(start.replace(tzinfo=None), "us")
    offsets = np.round(np.asarray(t_s, dtype=float) * 1e6).astype("int64")
    stamps = np.datetime_as_string(base + offsets.astype("timedelta64[us]"), unit="us")
    return [s + "Z" for s in np.atleast_1d(stamps)]


@dataclass(frozen=True)
class GeoPoint:
    """A task or station: id, kind, local xyz and lon/lat/height, work time."""

    id: str
    kind: str
    xyz: np.ndarray
    llh: np.ndarray
    work_s: float = 0.0


@dataclass(frozen=True)
class GeoTrack:
    """One drone's whole timeline: plan times, local xyz and lon/lat/height; its visits."""

    id: str
    t_s: np.ndarray
    xyz: np.ndarray
    llh: np.ndarray
    visits: tuple


@dataclass(frozen=True)
class GeoPlan:
    """A timed plan on the globe (see :func:`geo_plan`)."""

    name: str
    georef: Georef
    start: dt.datetime
    tracks: tuple[GeoTrack, ...]
    points: tuple[GeoPoint, ...]
    separation_m: float
    vertical_separation_m: float
    shape: str
    time_buffer_s: float
    cruise_speed: float

    @property
    def end_s(self) -> float:
        """The last time of any drone's timeline (s after the start)."""
        return max((float(t.t_s[-1]) for t in self.tracks), default=0.0)

    @cached_property
    def points_by_id(self) -> dict[str, GeoPoint]:
        """The tasks and stations by id."""
        return {p.id: p for p in self.points}

    def point(self, ident: str) -> GeoPoint:
        """The task or station called ``ident``."""
        try:
            return self.points_by_id[ident]
        except KeyError:
            raise InputError(f"plan: no task or station '{ident}' in the scenario") from None


def export_georef(scenario, schedule, origin: Georef | None) -> Georef:
    """The georeference an export uses: the city's, or ``--origin`` for an unreferenced one.

    Raises
    ------
    InputError
        When neither is there, when ``--origin`` is given for a georeferenced city, or
        when the plan was made in another frame than the scenario's city.
    """
    city = scenario.city.georef
    plan = getattr(schedule, "georef", None)
    if city is not None and plan is not None and plan.crs != city.crs:
        raise InputError(f"the plan's georeference ({plan.crs}) is not the one of "
                         f"{scenario.source}'s city ({city.crs}); was it made for another "
                         f"city file?")
    if origin is not None:
        if city is not None:
            raise InputError(f"--origin: {scenario.source}'s city is already georeferenced "
                             f"(local (0, 0) at lon {city.origin[0]:.6f}, lat "
                             f"{city.origin[1]:.6f}); drop --origin")
        return origin
    if city is not None:
        return city
    raise InputError(f"{scenario.source}: the city is not georeferenced (no crs/origin: a "
                     f"preset, metric GeoJSON or mesh); give --origin LON,LAT to place its "
                     f"local (0, 0) on the globe")


def geo_plan(scenario, schedule, georef: Georef, start: dt.datetime) -> GeoPlan:
    """Place ``schedule`` (made for ``scenario``) on the globe with ``georef``."""
    points = []
    for kind, items in (("station", scenario.stations), ("task", scenario.tasks)):
        if not items:
            continue
        xyz = np.array([it.xyz for it in items], dtype=float)
        llh = georef.xyz_to_lonlat(xyz)
        for k, it in enumerate(items):
            points.append(GeoPoint(it.id, kind, xyz[k], llh[k], getattr(it, "work_s", 0.0)))
    known = {p.id for p in points}
    tracks = []
    for u in schedule.uavs:
        for v in u.visits:
            if v.node not in known:
                raise InputError(f"plan: uav '{u.id}' visits '{v.node}', which "
                                 f"{scenario.source} does not have; was the plan made for "
                                 f"another scenario?")
        xyz = np.asarray(u.trajectory.xyz_m, dtype=float)
        tracks.append(GeoTrack(u.id, np.asarray(u.trajectory.t_s, dtype=float), xyz,
                               georef.xyz_to_lonlat(xyz), tuple(u.visits)))
    rules = scenario.conflicts
    return GeoPlan(name=scenario.name, georef=georef, start=start, tracks=tuple(tracks),
                   points=tuple(points), separation_m=rules.separation_m,
                   vertical_separation_m=rules.vertical_separation_m, shape=rules.shape,
                   time_buffer_s=float(getattr(rules, "time_buffer_s", 0.0) or 0.0),
                   cruise_speed=scenario.uav.v_horizontal)
