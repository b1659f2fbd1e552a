"""The fingerprint of a scenario: what a plan was planned on, as a hash.

A plan (``mctp.plan/1``) records the fingerprint of its scenario and the scenario's name,
so that a plan checked, drawn or re-held against another scenario, or against an edited
copy of its own (a station moved, a task's work time changed), is refused instead of
giving a silently wrong answer (:func:`mctp.plans.plan_binding.load_plan_for`).

The fingerprint is the SHA-256 of a canonical JSON text of

- the city's content: every building's id, roof height (to the millimetre) and footprint
  (its coordinates to the millimetre, as the city file stores them), the bounds and, for
  a georeferenced city, its local frame (``crs``) and ground height: the same metres
  placed elsewhere on the globe are another city; not the city's name or file name, nor
  the text layout of its file;
- the stations (id, xyz) and tasks (id, xyz, work time) in order;
- every setting that differs from its default (``[uav]``, ``[conflicts]``, ``[network]``,
  ``[fleet]``): a setting added to mctp later, left at its default, does not change the
  fingerprints of older plans.

The objective's weights (``[objective]``) are left out: they decide which plan is best,
not whether a plan is feasible, so a plan made with ``q1 = 0.5`` may be checked, drawn
and re-held against the same scenario with ``q1 = 0.05`` (the paper's Case 1 and Case 2).

The scenario's name is not part of it (the plan records it beside the fingerprint), so a
renamed copy of the same content matches. A scenario built in memory and the same
scenario saved and read back have the same fingerprint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

#: Decimals kept of every coordinate, height and setting (1 mm, as city files store them).
DECIMALS = 3

#: Sections of a fingerprint, in the order :func:`fingerprint_parts` lists them.
PARTS = ("city", "stations", "tasks", "settings")


def _number(value):
    if isinstance(value, bool) or not isinstance(value, float):
        return value
    rounded = round(value, DECIMALS)
    return 0.0 if rounded == 0 else rounded


def _digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def city_digest(city) -> str:
    """The hash of the city's content: ids, heights, footprints and bounds (to 1 mm).

    Footprints are snapped to the millimetre grid as the city file stores them
    (:meth:`mctp.geometry.city.buildings.City.to_geojson`), so a city and its saved copy agree.
    """
    import numpy as np
    import shapely

    geoms = shapely.normalize(shapely.set_precision(np.array(city.footprints, dtype=object),
                                                    10.0 ** -DECIMALS))
    coords = np.round(shapely.get_coordinates(geoms), DECIMALS) + 0.0  # no negative zeros
    sha = hashlib.sha256()
    sha.update(json.dumps([list(city.ids), [_number(float(h)) for h in city.heights_m],
                           [_number(float(b)) for b in city.bounds],
                           shapely.get_num_coordinates(geoms).tolist()]).encode("utf-8"))
    sha.update(np.ascontiguousarray(coords, dtype="<f8").tobytes())
    if city.georef is not None:  # where the local frame sits on the globe
        sha.update(json.dumps({"crs": city.georef.crs,
                               "ground_m": _number(float(city.georef.ground_m))}
                              ).encode("utf-8"))
    return sha.hexdigest()


def _non_default(settings) -> dict:
    default = type(settings)()
    return {f.name: _number(getattr(settings, f.name)) for f in dataclasses.fields(settings)
            if getattr(settings, f.name) != getattr(default, f.name)}


def fingerprint_parts(scenario) -> dict[str, str]:
    """The hash of each part of ``scenario``: ``{"city", "stations", "tasks", "settings"}``.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.

    Returns
    -------
    dict
        Hex SHA-256 digest per part; :func:`scenario_fingerprint` hashes them together.
    """
    settings = {name: _non_default(getattr(scenario, name))
                for name in ("uav", "conflicts", "network", "fleet")}
    return {
        "city": city_digest(scenario.city),
        "stations": _digest([[s.id, [_number(float(v)) for v in s.xyz]]
                             for s in scenario.stations]),
        "tasks": _digest([[t.id, [_number(float(v)) for v in t.xyz], _number(float(t.work_s))]
                          for t in scenario.tasks]),
        "settings": _digest({k: v for k, v in settings.items() if v}),
    }


def combine(parts: dict[str, str]) -> str:
    """The fingerprint from its parts (see :func:`fingerprint_parts`)."""
    return "sha256:" + _digest([parts[name] for name in PARTS])


def scenario_fingerprint(scenario) -> str:
    """The fingerprint of ``scenario``: ``"sha256:<64 hex digits>"``.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    """
    return combine(fingerprint_parts(scenario))


def short(fingerprint: str) -> str:
    """The first 12 hex digits of a fingerprint, for messages."""
    return fingerprint.removeprefix("sha256:")[:12]
