"""Strategic deconfliction of operational intents: all pairs of drones' volumes in 4D.

:func:`check_intents` reads an operational intents document (``mctp export --format
f3548``, or any ``{"operational_intents": [{"uav", "volumes": [Volume4D, ...]}]}``),
reads every Volume4D in the standard's JSON shape (checking the fields it uses), and
reports each pair of volumes of different drones whose time windows overlap (for a
positive time), whose altitude ranges overlap and whose outlines intersect, as a UTM
system's strategic deconfliction would. Outlines are compared in an azimuthal
equidistant frame centred on the volumes (:mod:`mctp.geo`).
"""

from __future__ import annotations

import datetime as dt
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from mctp.errors import InputError
from mctp.export.f3548 import intersecting_pairs
from mctp.export.geoplan import parse_start
from mctp.geo import Georef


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


def _volume(raw: object, where: str):
    """(lng, lat, lower, upper, start, end) of one Volume4D in the F3548 JSON shape."""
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
    try:
        lat = np.array([_number(p["lat"], f"{where}: lat") for p in vertices])
        lng = np.array([_number(p["lng"], f"{where}: lng") for p in vertices])
    except (KeyError, TypeError):
        raise InputError(f"{where}: every vertex must be {{\"lat\", \"lng\"}}") from None
    for alt, name in ((lower, "altitude_lower"), (upper, "altitude_upper")):
        if not isinstance(alt, dict) or alt.get("reference") != "W84" or \
                alt.get("units") != "M":
            raise InputError(f"{where}: {name} must be {{value, reference: \"W84\", units: "
                             f"\"M\"}}")
    z0 = _number(lower.get("value"), f"{where}: altitude_lower.value")
    z1 = _number(upper.get("value"), f"{where}: altitude_upper.value")
    t0 = parse_start(str(t_start), f"{where}: time_start")
    t1 = parse_start(str(t_end), f"{where}: time_end")
    if not z1 >= z0 or not t1 >= t0:
        raise InputError(f"{where}: altitude_upper/time_end must not be below "
                         f"altitude_lower/time_start")
    return lng, lat, z0, z1, t0, t1


def _volumes(doc: object, source: str):
    if not isinstance(doc, dict) or not isinstance(doc.get("operational_intents"), list):
        raise InputError(f"{source}: must be an object with an operational_intents list")
    rows = []
    for k, intent in enumerate(doc["operational_intents"]):
        where = f"{source}: operational_intents[{k}]"
        if not isinstance(intent, dict) or not isinstance(intent.get("volumes"), list):
            raise InputError(f"{where}: must be an object with a volumes list")
        uav = str(intent.get("uav", k))
        for v, raw in enumerate(intent["volumes"]):
            rows.append((k, uav, v, *_volume(raw, f"{where}.volumes[{v}]")))
    return rows


def check_intents(path: str | Path) -> IntentsReport:
    """Test all pairs of drones' volumes in ``path`` for 4D intersection."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path.name}: malformed JSON: {exc}") from None
    rows = _volumes(doc, path.name)
    n_uavs = len(doc["operational_intents"])
    if len(rows) < 2:
        return IntentsReport(len(rows), n_uavs, ())
    lng = np.concatenate([r[3] for r in rows])
    lat = np.concatenate([r[4] for r in rows])
    frame = Georef.at(float((lng.min() + lng.max()) / 2), float((lat.min() + lat.max()) / 2))
    x, y, _ = frame.to_local(lng, lat)
    sizes = np.cumsum([0] + [len(r[3]) for r in rows])
    outlines = np.empty(len(rows), dtype=object)
    outlines[:] = [shapely.Polygon(np.column_stack([x[s:e], y[s:e]]))
                   for s, e in zip(sizes[:-1], sizes[1:], strict=True)]
    outlines = shapely.make_valid(outlines)
    epoch = min(r[7] for r in rows)

    def seconds(t: dt.datetime) -> float:
        return (t - epoch).total_seconds()

    owner = np.array([r[0] for r in rows])
    t0 = np.array([seconds(r[7]) for r in rows])
    t1 = np.array([seconds(r[8]) for r in rows])
    z0 = np.array([r[5] for r in rows])
    z1 = np.array([r[6] for r in rows])
    pairs = intersecting_pairs(owner, t0, t1, outlines, z0, z1)
    out = []
    for i, j in pairs:
        out.append({"a": {"uav": rows[i][1], "volume": rows[i][2]},
                    "b": {"uav": rows[j][1], "volume": rows[j][2]},
                    "overlap_s": round(float(min(t1[i], t1[j]) - max(t0[i], t0[j])), 6)})
    return IntentsReport(len(rows), n_uavs, tuple(out))
