"""KML export (simplekml): a gx:Track per drone, tasks and stations as placemarks.

Each track pairs ``<when>`` (absolute UTC times) with ``<gx:coord>`` (lon lat height);
altitudes are relative to the ground (``relativeToGround``), as are the placemarks'.
Google Earth plays the tracks with its time slider.
"""

from __future__ import annotations

from pathlib import Path

from mctp.errors import InputError
from mctp.export.geoplan import GeoPlan, rfc3339


def plan_kml(plan: GeoPlan):
    """The plan as a ``simplekml.Kml`` document."""
    try:
        import simplekml
    except ImportError:
        raise InputError("--format kml needs simplekml: pip install simplekml") from None
    doc = simplekml.Kml(name=plan.name)
    drones = doc.newfolder(name="drones")
    for track in plan.tracks:
        trk = drones.newgxtrack(name=track.id)
        trk.altitudemode = simplekml.AltitudeMode.relativetoground
        trk.newwhen(rfc3339(plan.start, track.t_s))
        trk.newgxcoord([(float(a), float(b), float(c)) for a, b, c in track.llh])
    for kind in ("task", "station"):
        folder = doc.newfolder(name=f"{kind}s")
        for p in plan.points:
            if p.kind != kind:
                continue
            mark = folder.newpoint(name=p.id, coords=[tuple(map(float, p.llh))])
            mark.altitudemode = simplekml.AltitudeMode.relativetoground
            mark.description = (f"{kind}, {p.llh[2]:.2f} m above ground"
                                + (f", work {p.work_s:g} s" if kind == "task" else ""))
    return doc


def write_kml(plan: GeoPlan, path: Path) -> list[Path]:
    """Write the KML file; return the paths written."""
    path.write_text(plan_kml(plan).kml(format=False), encoding="utf-8")
    return [path]
