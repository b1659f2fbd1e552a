"""Georeference: longitude/latitude/height <-> local metres, the city's CRS and origin.

mctp plans in a local metric frame (x east, y north, z up, metres; z is the height above
the ground). A georeferenced city carries a :class:`Georef`, the one place where that
frame meets the globe: every conversion between WGS 84 longitude/latitude and local
metres goes through it (pyproj, imported lazily).

The local frame of an imported city is an azimuthal equidistant projection (WGS 84)
centred on the city's longitude/latitude box, with a false easting and northing that put
the padded south-west corner of the buildings at (0, 0), so coordinates are positive.
Why azimuthal equidistant rather than a UTM zone: its scale error grows only with the
square of the distance from the centre (about 4e-7 at 10 km, well under a millimetre per
kilometre), whereas UTM's scale factor is 0.9996 on its central meridian and up to 1.0010
at a zone's edge (0.4-1 m per km), and a city on a zone boundary or near a pole has no
good zone at all. Distances and flight times computed in local metres are then ground
truth for any city.

Heights are heights above the ground and pass through unchanged. Formats that need an
absolute altitude (ASTM F3548 volumes on WGS 84, Cesium) add :attr:`Georef.ground_m`, the
ground's height above the WGS 84 ellipsoid (0 unless given).

In a city file the georeference is two members (see the README's Files section)::

    "crs": {"type": "name", "properties": {"name": "+proj=aeqd +lat_0=... +x_0=... ..."}},
    "origin": {"lon": 24.93, "lat": 60.16, "ground_m": 0.0}

``crs`` (in the GeoJSON 2008 style that GDAL and QGIS read) defines the local frame;
``origin`` is the longitude/latitude of local (0, 0), for people, and must agree with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mctp.errors import InputError

#: The geographic CRS of every longitude/latitude mctp reads or writes.
WGS84 = "EPSG:4326"

#: How far (m) the ``origin`` member of a city file may sit from the point its ``crs``
#: puts at local (0, 0).
ORIGIN_TOLERANCE_M = 1.0


def _pyproj():
    try:
        import pyproj
    except ImportError:  # pragma: no cover - pyproj is a core dependency
        raise InputError("georeferencing needs pyproj: pip install pyproj") from None
    return pyproj


def aeqd_definition(lon0: float, lat0: float, false_easting_m: float = 0.0,
                    false_northing_m: float = 0.0) -> str:
    """The PROJ string of the azimuthal equidistant frame centred at ``(lon0, lat0)``."""
    return (f"+proj=aeqd +lat_0={lat0:.9f} +lon_0={lon0:.9f} +x_0={false_easting_m:.4f} "
            f"+y_0={false_northing_m:.4f} +datum=WGS84 +units=m +no_defs +type=crs")


def check_lonlat(lon, lat, where: str) -> None:
    """Raise InputError unless every ``lon`` is in [-180, 180] and ``lat`` in [-90, 90]."""
    lon, lat = np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)
    bad = ~(np.isfinite(lon) & np.isfinite(lat) & (np.abs(lon) <= 180) & (np.abs(lat) <= 90))
    if bad.any():
        k = int(np.flatnonzero(bad.ravel())[0])
        raise InputError(f"{where}: not a longitude/latitude: "
                         f"({lon.ravel()[k]!r}, {lat.ravel()[k]!r})")


@dataclass(frozen=True)
class Georef:
    """Where a local metric frame sits on the globe.

    Parameters
    ----------
    crs
        The local frame as a projected CRS (anything :meth:`pyproj.CRS.from_user_input`
        takes; mctp writes a PROJ string). Its x, y are mctp's local metres.
    ground_m
        Height of the ground above the WGS 84 ellipsoid (m), for absolute altitudes.
    source_crs
        The CRS the city's data came in (for the record).
    """

    crs: str
    ground_m: float = 0.0
    source_crs: str = WGS84

    def __post_init__(self) -> None:
        if not isinstance(self.crs, str) or not self.crs.strip():
            raise InputError("georeference: crs must be a non-empty string")
        if not math.isfinite(self.ground_m):
            raise InputError(f"georeference: ground_m must be finite, got {self.ground_m}")
        pyproj = _pyproj()
        try:
            crs = pyproj.CRS.from_user_input(self.crs)
        except Exception:  # noqa: BLE001 - pyproj.exceptions.CRSError and friends
            raise InputError(f"georeference: unknown CRS {self.crs!r}") from None
        if not crs.is_projected:
            raise InputError(f"georeference: crs must be a projected (metric) CRS, got "
                             f"{self.crs!r}")

    # ------------------------------------------------------------ construction

    @classmethod
    def at(cls, lon: float, lat: float, ground_m: float = 0.0) -> Georef:
        """A frame with local (0, 0) at ``(lon, lat)`` (what ``--origin LON,LAT`` means)."""
        check_lonlat(lon, lat, "origin")
        return cls(aeqd_definition(lon, lat), ground_m=ground_m)

    @classmethod
    def for_lonlat(cls, lon, lat, pad_m: float, ground_m: float = 0.0,
                   source_crs: str = WGS84) -> Georef:
        """The frame for data at ``lon``, ``lat``: centred on their box, (0, 0) at its
        south-west corner padded by ``pad_m``."""
        lon, lat = np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)
        check_lonlat(lon, lat, "georeference")
        lon0 = (lon.min() + lon.max()) / 2
        lat0 = (lat.min() + lat.max()) / 2
        centred = cls(aeqd_definition(lon0, lat0), ground_m=ground_m, source_crs=source_crs)
        x, y = centred.to_local(lon, lat)[:2]
        return cls(aeqd_definition(lon0, lat0, pad_m - float(x.min()), pad_m - float(y.min())),
                   ground_m=ground_m, source_crs=source_crs)

    # ------------------------------------------------------------ conversions

    @cached_property
    def _forward(self):
        return _pyproj().Transformer.from_crs(WGS84, self.crs, always_xy=True)

    @cached_property
    def _inverse(self):
        return _pyproj().Transformer.from_crs(self.crs, WGS84, always_xy=True)

    def to_local(self, lon, lat, height=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local ``(x, y, z)`` in metres of WGS 84 ``lon``, ``lat`` and height above ground."""
        lon = np.asarray(lon, dtype=float)
        lat = np.asarray(lat, dtype=float)
        x, y = self._forward.transform(lon, lat)
        z = np.zeros_like(lon) if height is None else np.asarray(height, dtype=float)
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float), z

    def to_lonlat(self, x, y, z=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """WGS 84 ``(lon, lat, height above ground)`` of local metres ``x, y, z``."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        lon, lat = self._inverse.transform(x, y)
        h = np.zeros_like(x) if z is None else np.asarray(z, dtype=float)
        return np.asarray(lon, dtype=float), np.asarray(lat, dtype=float), h

    def xyz_to_lonlat(self, xyz) -> np.ndarray:
        """``(n, 3)`` local points as ``(n, 3)`` columns lon, lat, height above ground."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        return np.column_stack(self.to_lonlat(xyz[:, 0], xyz[:, 1], xyz[:, 2]))

    def lonlat_to_xyz(self, llh) -> np.ndarray:
        """``(n, 3)`` lon, lat, height above ground as ``(n, 3)`` local points."""
        llh = np.asarray(llh, dtype=float).reshape(-1, 3)
        return np.column_stack(self.to_local(llh[:, 0], llh[:, 1], llh[:, 2]))

    @property
    def origin(self) -> tuple[float, float]:
        """Longitude and latitude of local (0, 0)."""
        lon, lat, _ = self.to_lonlat(0.0, 0.0)
        return float(lon), float(lat)

    # ------------------------------------------------------------ city-file members

    def to_json(self) -> dict:
        """The ``crs`` and ``origin`` members of a city file (or plan file)."""
        lon, lat = self.origin
        return {"crs": {"type": "name", "properties": {"name": self.crs}},
                "origin": {"lon": round(lon, 9), "lat": round(lat, 9),
                           "ground_m": self.ground_m, "source_crs": self.source_crs}}

    @classmethod
    def from_json(cls, doc: dict, source: str) -> Georef | None:
        """The georeference in the ``crs``/``origin`` members of ``doc``, or None.

        Raises
        ------
        InputError
            When only one of them is there, either is malformed, or they disagree.
        """
        crs_doc, origin = doc.get("crs"), doc.get("origin")
        if crs_doc is None and origin is None:
            return None
        if crs_doc is None or origin is None:
            missing = "crs" if crs_doc is None else "origin"
            raise InputError(f"{source}: a georeferenced city needs both crs and origin; "
                             f"{missing} is missing")
        name = crs_doc.get("properties", {}).get("name") if isinstance(crs_doc, dict) else None
        if not isinstance(name, str):
            raise InputError(f"{source}: crs must be {{\"type\": \"name\", \"properties\": "
                             f"{{\"name\": CRS}}}}")
        if not isinstance(origin, dict) or not all(
                isinstance(origin.get(k), int | float) and not isinstance(origin.get(k), bool)
                for k in ("lon", "lat")):
            raise InputError(f"{source}: origin must be {{\"lon\": number, \"lat\": number}}")
        ground = origin.get("ground_m", 0.0)
        if isinstance(ground, bool) or not isinstance(ground, int | float):
            raise InputError(f"{source}: origin: ground_m must be a number, got {ground!r}")
        try:
            georef = cls(name, float(ground), str(origin.get("source_crs", WGS84)))
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None
        x, y, _ = georef.to_local(origin["lon"], origin["lat"])
        off = math.hypot(float(x), float(y))
        if not math.isfinite(off) or off > ORIGIN_TOLERANCE_M:
            raise InputError(f"{source}: origin ({origin['lon']}, {origin['lat']}) is "
                             f"{off:.1f} m from local (0, 0) of crs; they disagree")
        return georef


def parse_origin(text: str, option: str = "--origin") -> Georef:
    """Read ``"LON,LAT"`` (degrees) into the frame with local (0, 0) there."""
    parts = text.split(",")
    try:
        lon, lat = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"{option}: expected LON,LAT in degrees, got '{text}'") from None
    check_lonlat(lon, lat, option)
    return Georef.at(lon, lat)
