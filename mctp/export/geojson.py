"""GeoJSON export: one LineString Feature per drone, tasks and stations as Points.

Coordinates are ``[lon, lat, height above ground]`` (WGS 84, RFC 7946). Each drone's
Feature has the properties ``kind = "uav"``, ``id``, ``times_s`` (one plan time per
vertex), ``start`` (the absolute time of ``times_s = 0``) and its ``visits``.
"""

from __future__ import annotations

import json
from pathlib import Path

from mctp.export.geoplan import GeoPlan, rfc3339

#: Decimal places of longitude/latitude (1e-9 degrees is 0.1 mm) and of heights.
LONLAT_DECIMALS = 9
HEIGHT_DECIMALS = 3


def _coords(llh) -> list:
    return [[round(float(lon), LONLAT_DECIMALS), round(float(lat), LONLAT_DECIMALS),
             round(float(h), HEIGHT_DECIMALS)] for lon, lat, h in llh]


def plan_geojson(plan: GeoPlan) -> dict:
    """The plan as a GeoJSON FeatureCollection dict."""
    start = rfc3339(plan.start, [0.0])[0]
    features = []
    for track in plan.tracks:
        features.append({
            "type": "Feature", "id": track.id,
            "properties": {"kind": "uav", "id": track.id, "start": start,
                           "times_s": track.t_s.tolist(),
                           "visits": [v.to_json() for v in track.visits]},
            "geometry": {"type": "LineString", "coordinates": _coords(track.llh)}})
    for p in plan.points:
        props = {"kind": p.kind, "id": p.id, "height_m": round(float(p.llh[2]), 3)}
        if p.kind == "task":
            props["work_s"] = p.work_s
        features.append({"type": "Feature", "id": p.id, "properties": props,
                         "geometry": {"type": "Point", "coordinates": _coords([p.llh])[0]}})
    return {"type": "FeatureCollection", "name": plan.name, "start": start,
            "features": features}


def write_geojson(plan: GeoPlan, path: Path) -> list[Path]:
    """Write the GeoJSON file; return the paths written."""
    path.write_text(json.dumps(plan_geojson(plan)), encoding="utf-8")
    return [path]
