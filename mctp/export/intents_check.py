"""Strategic deconfliction of operational intents: all pairs of drones' volumes in 4D.

:func:`check_intents` reads an operational intents document (``mctp export --format
f3548``, or any ``{"operational_intents": [{"uav", "volumes": [Volume4D, ...]}]}``),
parses every Volume4D with the ``uas_standards`` F3548 model, and reports each pair of
volumes of different drones whose time windows overlap (for a positive time), whose
altitude ranges overlap and whose outlines intersect, as a UTM system's strategic
deconfliction would. Outlines are compared in an azimuthal equidistant frame centred on
the volumes (:mod:`mctp.geo`).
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


def _volumes(doc: object, source: str):
    from implicitdict import ImplicitDict
    from uas_standards.astm.f3548.v21.api import Volume4D

    if not isinstance(doc, dict) or not isinstance(doc.get("operational_intents"), list):
        raise InputError(f"{source}: must be an object with an operational_intents list")
    rows = []
    for k, intent in enumerate(doc["operational_intents"]):
        where = f"{source}: operational_intents[{k}]"
        if not isinstance(intent, dict) or not isinstance(intent.get("volumes"), list):
            raise InputError(f"{where}: must be an object with a volumes list")
        uav = str(intent.get("uav", k))
        for v, raw in enumerate(intent["volumes"]):
            vw = f"{where}.volumes[{v}]"
            try:
                vol = ImplicitDict.parse(raw, Volume4D)
                vertices = vol.volume.outline_polygon.vertices
                lat = [float(p.lat) for p in vertices]
                lng = [float(p.lng) for p in vertices]
                z0 = float(vol.volume.altitude_lower.value)
                z1 = float(vol.volume.altitude_upper.value)
                t0 = parse_start(str(vol.time_start.value), vw + ".time_start")
                t1 = parse_start(str(vol.time_end.value), vw + ".time_end")
            except InputError:
                raise
            except Exception as exc:  # noqa: BLE001 - implicitdict raises many kinds
                raise InputError(f"{vw}: not an F3548 Volume4D with an outline polygon, "
                                 f"altitude bounds and times: {' '.join(str(exc).split())}"
                                 ) from None
            if len(lat) < 3:
                raise InputError(f"{vw}: outline_polygon needs at least 3 vertices")
            if not z1 >= z0 or not t1 >= t0:
                raise InputError(f"{vw}: altitude_upper/time_end must not be below "
                                 f"altitude_lower/time_start")
            rows.append((k, uav, v, np.array(lng), np.array(lat), z0, z1, t0, t1))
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
