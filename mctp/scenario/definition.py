"""The scenario: tasks, charging stations, the drone model, weights and rules; TOML io.

A scenario file has the format ``mctp.scenario/1`` (see the README). Every value is
validated when it is read, and a bad one gives one line naming the file, the field and
the entity, for example::

    scenario.toml: tasks[3] (id 'i4'): work_s must be >= 0, got -5
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import UnionType
from typing import Any, Union, get_args, get_origin, get_type_hints

import numpy as np

from mctp.domain.types import (
    ConflictRules,
    Fleet,
    FlightDataSettings,
    NetworkSettings,
    ObjectiveWeights,
    Station,
    Task,
    UavModel,
    Xyz,
    require,
    within,
)
from mctp.errors import InputError, closest_hint
from mctp.geometry.city.buildings import City
from mctp.geometry.legs.site import Site
from mctp.support.input_files import load_toml

SCENARIO_FORMAT = "mctp.scenario/1"

__all__ = ["SCENARIO_FORMAT", "ConflictRules", "FlightDataSettings", "Fleet", "NetworkSettings",
           "ObjectiveWeights", "Scenario", "Station", "Task", "UavModel", "Xyz", "load_scenario",
           "save_scenario", "scenario_to_dict", "scenario_to_toml", "within"]


@dataclass(frozen=True)
class Scenario:
    """A whole planning problem: the city, stations, tasks, drone, weights and rules."""

    name: str
    city: City
    stations: tuple[Station, ...]
    tasks: tuple[Task, ...]
    uav: UavModel = field(default_factory=UavModel)
    objective: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    conflicts: ConflictRules = field(default_factory=ConflictRules)
    network: NetworkSettings = field(default_factory=NetworkSettings)
    city_file: str = "city.geojson"
    source: str = "<scenario>"
    fleet: Fleet = field(default_factory=Fleet)
    flight_data: FlightDataSettings = field(default_factory=FlightDataSettings)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stations", tuple(self.stations))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        require(len(self.stations) > 0, f"{self.source}: stations: at least one is needed")
        require(len(self.tasks) > 0, f"{self.source}: tasks: at least one is needed")
        m, n = len(self.stations), len(self.tasks)
        for name in ("min_uavs", "max_uavs"):
            value = getattr(self.fleet, name)
            require(value is None or value <= m,
                     f"{self.source}: fleet: {name} = {value} is more than the {m} stations "
                     "(one drone each)")
        require(self.fleet.min_uavs <= n,
                 f"{self.source}: fleet: min_uavs = {self.fleet.min_uavs} is more than the "
                 f"{n} tasks (each flying drone serves one)")
        seen: dict[str, str] = {}
        for kind, items in (("stations", self.stations), ("tasks", self.tasks)):
            for k, item in enumerate(items):
                where = f"{self.source}: {kind}[{k}] (id '{item.id}')"
                require(item.id not in seen,
                         f"{where}: id is used twice (also {seen.get(item.id)})")
                seen[item.id] = f"{kind}[{k}]"

    @property
    def georef(self):
        """The city's :class:`mctp.geometry.city.georeference.Georef`, or ``None`` when it is
        unreferenced."""
        return self.city.georef

    @property
    def terminals(self) -> tuple[Station | Task, ...]:
        """Stations first, then tasks: the nodes that the flight data connect."""
        return self.stations + self.tasks

    @property
    def terminal_ids(self) -> tuple[str, ...]:
        """Ids of :attr:`terminals` in the same order."""
        return tuple(t.id for t in self.terminals)

    @property
    def site(self) -> Site:
        """What the geometry builds on (:class:`~mctp.geometry.legs.site.Site`): the city,
        the terminals, the drone and the network and flight data settings."""
        return Site(self.city, self.terminal_ids, np.array([t.xyz for t in self.terminals]),
                    len(self.stations), np.array([t.work_s for t in self.tasks]), self.uav,
                    self.network, self.flight_data)

    def check_against_city(self) -> None:
        """Raise :class:`InputError` for a terminal inside a building, within the network's
        safety margin of one (``network.margin_m``), or out of bounds."""
        from mctp.scenario.plausibility import in_degree_box

        margin = self.network.margin_m
        if self._clear_of_city(margin):
            return
        for kind, items in (("stations", self.stations), ("tasks", self.tasks)):
            for k, item in enumerate(items):
                where = f"{self.source}: {kind}[{k}] (id '{item.id}')"
                x, y, z = item.xyz
                x0, y0, x1, y1 = self.city.bounds
                degrees = (" (it looks like longitude/latitude degrees; the city is in metres)"
                           if in_degree_box(x, y) else "")
                require(x0 <= x <= x1 and y0 <= y <= y1,
                        f"{where}: xyz {list(item.xyz)} is outside the city's bounds "
                        f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}]{degrees}")
                hit = self.city.building_at(item.xyz)
                require(hit is None, f"{where}: xyz {list(item.xyz)} is inside building '{hit}'")
                hit = self.city.building_at(item.xyz, margin)
                require(hit is None,
                        f"{where}: xyz {list(item.xyz)} is within the {margin:g} m safety "
                        f"margin (network.margin_m) of building '{hit}'")

    def _clear_of_city(self, margin: float) -> bool:
        """Whether every terminal passes :meth:`check_against_city`'s tests, in three
        batched tests (in bounds, then :meth:`City.points_clear` with no margin and with
        ``margin``: the building tests of :meth:`City.building_at`, all points at once)."""
        xyz = np.array([t.xyz for t in self.terminals], dtype=float).reshape(-1, 3)
        x0, y0, x1, y1 = self.city.bounds
        in_bounds = ((x0 <= xyz[:, 0]) & (xyz[:, 0] <= x1) & (y0 <= xyz[:, 1])
                     & (xyz[:, 1] <= y1))
        return bool(in_bounds.all() and self.city.points_clear(xyz, 0.0).all()
                    and self.city.points_clear(xyz, margin).all())


# ---------------------------------------------------------------- reading TOML tables


def _coerce(value: Any, hint: Any, name: str) -> Any:
    """Convert a TOML value to the field type ``hint`` or raise a short message."""
    origin = get_origin(hint)
    if origin in (Union, UnionType):
        options = [a for a in get_args(hint) if a is not type(None)]
        return _coerce(value, options[0], name)
    if hint is float:
        require(isinstance(value, int | float) and not isinstance(value, bool),
                 f"{name} must be a number, got {value!r}")
        require(math.isfinite(value), f"{name} must be a finite number, got {value}")
        return float(value)
    if hint is int:
        require(isinstance(value, int) and not isinstance(value, bool),
                 f"{name} must be an integer, got {value!r}")
        return value
    if hint is str:
        require(isinstance(value, str), f"{name} must be a string, got {value!r}")
        return value
    if origin is tuple:
        require(isinstance(value, list) and len(value) == 3,
                 f"{name} must be a list of 3 numbers, got {value!r}")
        return tuple(_coerce(v, float, name) for v in value)
    raise TypeError(f"unsupported field type {hint!r}")  # pragma: no cover - programming error


@functools.cache
def _fields_of(cls: type) -> tuple[dict, dict]:
    """The type hints and fields of the dataclass ``cls`` (read once per class)."""
    return get_type_hints(cls), {f.name: f for f in dataclasses.fields(cls)}


def read_table(table: Any, cls: type, where: str) -> Any:
    """Build the dataclass ``cls`` from a TOML table, naming ``where`` in any error.

    Unknown keys are refused with the closest known one suggested; missing required
    fields and wrong types are named.
    """
    require(isinstance(table, dict), f"{where}: must be a table, got {table!r}")
    hints, fields = _fields_of(cls)
    for key in table:
        if key not in fields:  # the hint only when needed (thousands of tasks)
            raise InputError(f"{where}: unknown key '{key}'" + closest_hint(key, fields))
    kwargs = {}
    for name, f in fields.items():
        if name in table:
            try:
                kwargs[name] = _coerce(table[name], hints[name], name)
            except InputError as exc:
                raise InputError(f"{where}: {exc}") from None
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise InputError(f"{where}: missing required field '{name}'")
    try:
        return cls(**kwargs)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


_TOP_KEYS = ("format", "name", "city", "uav", "objective", "conflicts", "network", "fleet",
             "flight_data", "stations", "tasks")


def _entities(doc: dict, key: str, cls: type, where: str) -> list:
    items = doc.get(key, [])
    require(isinstance(items, list), f"{where}: {key} must be an array of tables ([[{key}]])")
    out = []
    for k, item in enumerate(items):
        ident = item.get("id") if isinstance(item, dict) else None
        label = f"{where}: {key}[{k}]" + (f" (id '{ident}')" if isinstance(ident, str) else "")
        out.append(read_table(item, cls, label))
    return out


def load_scenario(path: str | Path, plausibility: bool = True) -> Scenario:
    """Read a ``mctp.scenario/1`` TOML file and the city it names.

    With ``plausibility`` (the default) the checks of :mod:`mctp.scenario.plausibility` run too:
    an impossible value raises, an unusual one warns (:class:`mctp.errors.InputWarning`).

    Raises
    ------
    InputError
        One line naming the file, field and entity for any bad value, a missing file,
        malformed TOML, a terminal inside a building, within its safety margin or outside
        the city, or a value that cannot be right.
    """
    path = Path(path)
    where = path.name
    doc = load_toml(path)
    for key in doc:
        require(key in _TOP_KEYS, f"{where}: unknown key '{key}'" + closest_hint(key, _TOP_KEYS))
    fmt = doc.get("format")
    require(fmt == SCENARIO_FORMAT,
             f"{where}: format must be '{SCENARIO_FORMAT}', got {fmt!r}")
    name = doc.get("name", path.stem)
    require(isinstance(name, str), f"{where}: name must be a string, got {name!r}")
    city_table = doc.get("city")
    require(isinstance(city_table, dict) and isinstance(city_table.get("file"), str),
             f"{where}: city: missing required field 'file' (the city GeoJSON)")
    for key in city_table:
        require(key == "file", f"{where}: city: unknown key '{key}'" + closest_hint(key, ["file"]))
    city_path = path.parent / city_table["file"]
    city = City.load(city_path)
    scenario = Scenario(
        name=name,
        city=city,
        stations=tuple(_entities(doc, "stations", Station, where)),
        tasks=tuple(_entities(doc, "tasks", Task, where)),
        uav=read_table(doc.get("uav", {}), UavModel, f"{where}: uav"),
        objective=read_table(doc.get("objective", {}), ObjectiveWeights, f"{where}: objective"),
        conflicts=read_table(doc.get("conflicts", {}), ConflictRules, f"{where}: conflicts"),
        network=read_table(doc.get("network", {}), NetworkSettings, f"{where}: network"),
        city_file=city_table["file"],
        source=where,
        fleet=read_table(doc.get("fleet", {}), Fleet, f"{where}: fleet"),
        flight_data=read_table(doc.get("flight_data", {}), FlightDataSettings,
                               f"{where}: flight_data"),
    )
    if plausibility:
        from mctp.scenario.plausibility import enforce

        enforce(scenario)
    scenario.check_against_city()
    return scenario


def scenario_to_dict(scenario: Scenario) -> dict:
    """The TOML document of ``scenario`` as a plain dict (``fleet`` and ``flight_data``
    only when set)."""
    doc = {
        "format": SCENARIO_FORMAT,
        "name": scenario.name,
        "city": {"file": scenario.city_file},
        "uav": dataclasses.asdict(scenario.uav),
        "objective": dataclasses.asdict(scenario.objective),
        "conflicts": dataclasses.asdict(scenario.conflicts),
        "network": dataclasses.asdict(scenario.network),
        "stations": [{"id": s.id, "xyz": list(s.xyz)} for s in scenario.stations],
        "tasks": [{"id": t.id, "xyz": list(t.xyz), "work_s": t.work_s} for t in scenario.tasks],
    }
    if scenario.fleet != Fleet():
        doc["fleet"] = {k: v for k, v in dataclasses.asdict(scenario.fleet).items()
                        if v is not None}
    if scenario.flight_data != FlightDataSettings():
        doc["flight_data"] = {k: v for k, v in dataclasses.asdict(scenario.flight_data).items()
                              if v is not None}
    return doc


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")  # pragma: no cover


def scenario_to_toml(scenario: Scenario) -> str:
    """The scenario as TOML text, one line per value and ``xyz`` arrays inline."""
    doc = scenario_to_dict(scenario)
    lines = [f"{k} = {_toml_value(doc[k])}" for k in ("format", "name")]
    for table in ("city", "uav", "objective", "conflicts", "network", "fleet", "flight_data"):
        if table not in doc:
            continue
        lines += ["", f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in doc[table].items()]
    for array in ("stations", "tasks"):
        for item in doc[array]:
            lines += ["", f"[[{array}]]"] + [f"{k} = {_toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def save_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write ``scenario`` as TOML and its city as GeoJSON beside it; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scenario.city.save(path.parent / scenario.city_file)
    path.write_text(scenario_to_toml(scenario), encoding="utf-8")
    return path
