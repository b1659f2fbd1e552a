"""Strategic deconfliction of operational intents: all pairs of drones' volumes in 4D.

:func:`check_intents` reads an operational intents document (``mctp export --format
f3548``, or any ``{"operational_intents": [{"uav", "volumes": [Volume4D, ...]}]}``),
reads every Volume4D in the standard's JSON shape (checking the fields it uses), and
reports each pair of volumes of different drones whose time windows overlap (for a
positive time), whose altitude ranges overlap and whose outlines intersect, as a UTM
system's strategic deconfliction would. Outlines are compared in an azimuthal
equidistant frame centred on the volumes (:mod:`mctp.geometry.city.georeference`).
"""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from mctp.errors import InputError
from mctp.export.f3548 import intersecting_pairs
from mctp.export.geoplan import parse_start
from mctp.geometry.city.georeference import Georef
from mctp.support.input_files import load_json


@dataclass(frozen=True)
class IntentsReport:
    """The volumes read and the intersecting pairs found."""

    volumes: int
    uavs: int
    pairs: tuple[dict, ...]

    def to_json(self) -> dict:
        """``{"volumes", "intersections", "uavs", "pairs"}``."""
        return {"volumes": self.volumes, "intersections": len(self.pairs),
                "uavs": self.uavs, "pairs": list(self.pairs)}


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: must be a number, got {value!r}")
    return float(value)


ORDER_ERROR = "altitude_upper/time_end must not be below altitude_lower/time_start"

#: The RFC 3339 UTC times that numpy reads in bulk (others go through parse_start).
UTC_TIME = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d{1,6})?Z")


def _times(rows: list, wheres: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of every volume in microseconds (UTC, int64), checked in order."""
    texts = [r[6] for r in rows] + [r[7] for r in rows]
    if all(UTC_TIME.fullmatch(t) for t in texts):
        us = np.array([t[:-1] for t in texts], dtype="datetime64[us]").astype(np.int64)
    else:
        epoch = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
        n = len(rows)
        us = np.array([(parse_start(t, f"{wheres[k % n]}: "
                                       f"{'time_start' if k < n else 'time_end'}") - epoch)
                       // dt.timedelta(microseconds=1) for k, t in enumerate(texts)],
                      dtype=np.int64)
    t0, t1 = us[:len(rows)], us[len(rows):]
    bad = np.flatnonzero(t1 < t0)
    if len(bad):
        raise InputError(f"{wheres[bad[0]]}: {ORDER_ERROR}")
    return t0, t1


def _vertices(vertices: list, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(lat, lng) of one outline, each vertex checked (the slow path that names the
    bad vertex)."""
    try:
        lat = np.array([_number(p["lat"], f"{where}: lat") for p in vertices])
        lng = np.array([_number(p["lng"], f"{where}: lng") for p in vertices])
    except (KeyError, TypeError):
        raise InputError(f"{where}: every vertex must be {{\"lat\", \"lng\"}}") from None
    return lat, lng


def _volume(raw: object, where: str):
    """(vertices, lower, upper, start, end) of one Volume4D in the F3548 JSON shape (the
    vertices unread: :func:`_outlines` reads them all at once)."""
    try:
        vol = raw["volume"]
        vertices = vol["outline_polygon"]["vertices"]
        lower, upper = vol["altitude_lower"], vol["altitude_upper"]
        t_start, t_end = raw["time_start"]["value"], raw["time_end"]["value"]
    except (KeyError, TypeError):
        raise InputError(f"{where}: not an F3548 Volume4D (volume.outline_polygon.vertices, "
                         f"volume.altitude_lower/upper, time_start/time_end.value)") from None
    if not isinstance(vertices, list) or len(vertices) < 3:
        raise InputError(f"{where}: outline_polygon needs at least 3 vertices")
    for alt, name in ((lower, "altitude_lower"), (upper, "altitude_upper")):
        if not isinstance(alt, dict) or alt.get("reference") != "W84" or \
                alt.get("units") != "M":
            raise InputError(f"{where}: {name} must be {{value, reference: \"W84\", units: "
                             f"\"M\"}}")
    z0 = _number(lower.get("value"), f"{where}: altitude_lower.value")
    z1 = _number(upper.get("value"), f"{where}: altitude_upper.value")
    if not z1 >= z0:
        raise InputError(f"{where}: {ORDER_ERROR}")
    return vertices, z0, z1, str(t_start), str(t_end)


def _outlines(rows: list, wheres: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lng, lat, sizes) of every volume's vertices, read in bulk; on anything but
    numbers, the volumes are read one by one so that the error names the bad one."""
    flat = [p for r in rows for p in r[3]]
    try:
        lat = [p["lat"] for p in flat]
        lng = [p["lng"] for p in flat]
        numbers = set(map(type, lat)) | set(map(type, lng)) <= {int, float}
    except (KeyError, TypeError):
        numbers = False
    sizes = np.array([len(r[3]) for r in rows])
    if not numbers:
        read = [_vertices(r[3], where) for r, where in zip(rows, wheres, strict=True)]
        return (np.concatenate([v[1] for v in read]), np.concatenate([v[0] for v in read]),
                sizes)
    return np.array(lng, dtype=float), np.array(lat, dtype=float), sizes


def _volumes(doc: object, source: str):
    if not isinstance(doc, dict) or not isinstance(doc.get("operational_intents"), list):
        raise InputError(f"{source}: must be an object with an operational_intents list")
    rows, wheres = [], []
    for k, intent in enumerate(doc["operational_intents"]):
        where = f"{source}: operational_intents[{k}]"
        if not isinstance(intent, dict) or not isinstance(intent.get("volumes"), list):
            raise InputError(f"{where}: must be an object with a volumes list")
        uav = str(intent.get("uav", k))
        for v, raw in enumerate(intent["volumes"]):
            here = f"{where}.volumes[{v}]"
            rows.append((k, uav, v, *_volume(raw, here)))
            wheres.append(here)
    return rows, wheres


def check_intents(path: str | Path) -> IntentsReport:
    """Test all pairs of drones' volumes in ``path`` for 4D intersection."""
    path = Path(path)
    doc = load_json(path)
    rows, wheres = _volumes(doc, path.name)
    n_uavs = len(doc["operational_intents"])
    if not rows:
        return IntentsReport(0, n_uavs, ())
    lng, lat, sizes = _outlines(rows, wheres)
    us0, us1 = _times(rows, wheres)
    if len(rows) < 2:
        return IntentsReport(len(rows), n_uavs, ())
    frame = Georef.at(float((lng.min() + lng.max()) / 2), float((lat.min() + lat.max()) / 2))
    x, y, _ = frame.to_local(lng, lat)
    rings = shapely.linearrings(np.column_stack([x, y]),
                                indices=np.repeat(np.arange(len(rows)), sizes))
    outlines = shapely.make_valid(shapely.polygons(rings))
    epoch = us0.min()
    owner = np.array([r[0] for r in rows])
    t0, t1 = (us0 - epoch) / 1e6, (us1 - epoch) / 1e6
    z0 = np.array([r[4] for r in rows])
    z1 = np.array([r[5] for r in rows])
    pairs = intersecting_pairs(owner, t0, t1, outlines, z0, z1)
    out = []
    for i, j in pairs:
        out.append({"a": {"uav": rows[i][1], "volume": rows[i][2]},
                    "b": {"uav": rows[j][1], "volume": rows[j][2]},
                    "overlap_s": round(float(min(t1[i], t1[j]) - max(t0[i], t0[j])), 6)})
    return IntentsReport(len(rows), n_uavs, tuple(out))
