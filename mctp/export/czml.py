"""CZML export (czml3): a Cesium document with a clock and a sampled position per drone.

The document packet's clock runs from the plan's start to its end; each drone is a packet
whose ``position`` is ``cartographicDegrees`` samples ``[t, lon, lat, height, ...]`` with
``t`` the plan time (seconds after the ``epoch``, the start), interpolated linearly, and
whose ``path`` draws its track. Cesium heights are above the WGS 84 ellipsoid: the height
above ground plus the georeference's ``ground_m``. Tasks and stations are point packets.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.export.geoplan import GeoPlan


def plan_czml(plan: GeoPlan):
    """The plan as a ``czml3.Document``."""
    try:
        from czml3 import Clock, Document, Packet, Path, Point, Position, TimeInterval
    except ImportError:
        raise InputError("--format czml needs czml3: pip install czml3") from None
    start = plan.start
    end = start + dt.timedelta(seconds=max(plan.end_s, 1e-6))
    ground = plan.georef.ground_m
    packets = [Packet(id="document", name=plan.name, version="1.0",
                      clock=Clock(interval=TimeInterval(start=start, end=end),
                                  currentTime=start, multiplier=10))]
    for track in plan.tracks:
        samples = np.column_stack([track.t_s, track.llh[:, 0], track.llh[:, 1],
                                   track.llh[:, 2] + ground]).ravel().tolist()
        t_end = start + dt.timedelta(seconds=float(track.t_s[-1]))
        packets.append(Packet(
            id=track.id, name=track.id,
            availability=TimeInterval(start=start, end=max(t_end, end)),
            position=Position(epoch=start, cartographicDegrees=samples,
                              interpolationAlgorithm="LINEAR", interpolationDegree=1),
            point=Point(pixelSize=8),
            path=Path(width=2, leadTime=0, trailTime=120)))
    for p in plan.points:
        lon, lat, h = map(float, p.llh)
        packets.append(Packet(id=f"{p.kind}:{p.id}", name=p.id,
                              description=f"{p.kind}, {h:.2f} m above ground",
                              position=Position(cartographicDegrees=[lon, lat, h + ground]),
                              point=Point(pixelSize=6 if p.kind == "task" else 10)))
    return Document(packets=packets)


def write_czml(plan: GeoPlan, path: Path) -> list[Path]:
    """Write the CZML file; return the paths written."""
    path.write_text(plan_czml(plan).dumps(), encoding="utf-8")
    return [path]
