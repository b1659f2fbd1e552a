"""The plan file (``mctp.plan/1`` JSON): reading one back into a :class:`Schedule`, and
its compact form.

Writing the indented file is :meth:`Schedule.save` (the document is
:meth:`Schedule.to_json`); :func:`save_compact_plan` writes the same document as gzip of
JSON without indentation (``.plan.json.gz``, what experiment runs keep). Reading takes
either (gzip is told by its magic bytes), checks every field and names the file and the
entity in its one-line errors.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

from mctp.errors import InputError
from mctp.geometry.city.georeference import Georef
from mctp.geometry.flight.trajectory import Trajectory
from mctp.plans.schedule import PLAN_FORMAT, Schedule, UavSchedule, Visit
from mctp.support.input_files import load_json

#: The file name ending of a compact plan.
COMPACT_PLAN_SUFFIX = ".plan.json.gz"


def compact_plan_bytes(doc: dict) -> bytes:
    """``doc`` as gzip of JSON without indentation; the same document always gives the same
    bytes (header mtime 0, no file name, level 9; with the same zlib).

    The JSON is :func:`json.dumps` with compact separators and otherwise the options of
    the indented plan file (ASCII, ``NaN`` allowed), so both parse to the same document.
    """
    text = json.dumps(doc, separators=(",", ":"))
    return gzip.compress(text.encode("utf-8"), compresslevel=9, mtime=0)


def save_compact_plan(schedule: Schedule, path: str | Path) -> Path:
    """Write ``schedule``'s ``mctp.plan/1`` document to ``path`` as a compact plan
    (:func:`compact_plan_bytes`); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(compact_plan_bytes(schedule.to_json()))
    return path


def read_plan_file(path: str | Path) -> Schedule:
    """Read a ``mctp.plan/1`` file, indented or compact; errors name the file and the
    entity."""
    path = Path(path)
    where = path.name
    doc = load_json(path)
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        raise InputError(f"{where}: format must be '{PLAN_FORMAT}'")
    for key in ("objective", "conflicts", "stats"):
        if doc.get(key) is not None and not isinstance(doc[key], dict):
            raise InputError(f"{where}: {key} must be an object, got "
                             f"{type(doc[key]).__name__}")
    fingerprint, parts = doc.get("scenario_fingerprint") or "", doc.get("scenario_parts") or {}
    if not isinstance(fingerprint, str):
        raise InputError(f"{where}: scenario_fingerprint must be a string")
    if not isinstance(parts, dict) or not all(isinstance(v, str) for v in parts.values()):
        raise InputError(f"{where}: scenario_parts must be an object of strings")
    uavs_doc = doc.get("uavs")
    if not isinstance(uavs_doc, list):
        raise InputError(f"{where}: uavs must be a list")
    uavs = []
    for k, u in enumerate(uavs_doc):
        label = f"{where}: uavs[{k}]" + (f" (id '{u.get('id')}')" if isinstance(u, dict) else "")
        if not isinstance(u, dict) or not isinstance(u.get("id"), str):
            raise InputError(f"{label}: must be an object with a string id")
        visits_doc = u.get("visits")
        if not isinstance(visits_doc, list) or len(visits_doc) < 2:
            raise InputError(f"{label}: visits must list at least a start and an end")
        visits = []
        for v_k, v in enumerate(visits_doc):
            vl = f"{label}: visits[{v_k}]"
            if not isinstance(v, dict):
                raise InputError(f"{vl}: must be an object")
            try:
                node, kind = str(v["node"]), str(v["kind"])
                numbers = [float(v[key]) for key in ("arrive_s", "work_s", "hold_s")]
                depart = None if v.get("depart_s") is None else float(v["depart_s"])
            except (KeyError, TypeError, ValueError, OverflowError) as exc:
                raise InputError(f"{vl}: missing or bad field {exc}") from None
            if kind not in ("station", "task"):
                raise InputError(f"{vl}: kind must be 'station' or 'task', got '{kind}'")
            if not all(math.isfinite(x) for x in numbers) or (
                    depart is not None and not math.isfinite(depart)):
                raise InputError(f"{vl}: times must be finite numbers")
            visits.append(Visit(node, kind, *numbers, depart))
        try:
            traj = Trajectory.from_json(u.get("trajectory"), source=f"{label}: trajectory")
        except (ValueError, InputError) as exc:
            raise InputError(str(exc)) from None
        except (OverflowError, TypeError) as exc:  # e.g. an integer too large for a float
            raise InputError(f"{label}: trajectory: bad number: {exc}") from None
        uavs.append(UavSchedule(u["id"], tuple(visits), traj))
    georef_doc = doc.get("georef")
    if georef_doc is not None and not isinstance(georef_doc, dict):
        raise InputError(f"{where}: georef must be an object with crs and origin")
    georef = None if georef_doc is None else Georef.from_json(georef_doc, f"{where}: georef")
    return Schedule(str(doc.get("scenario", "")), str(doc.get("upper", "")),
                    str(doc.get("lower", "")), doc.get("seed"), doc.get("objective") or {},
                    doc.get("conflicts") or {}, tuple(uavs), doc.get("stats") or {}, georef,
                    scenario_fingerprint=fingerprint, scenario_parts=parts)


#: Another name of :func:`read_plan_file` (experiments, notebooks and the other commands
#: use it).
load_schedule = read_plan_file
