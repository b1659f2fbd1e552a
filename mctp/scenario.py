"""The scenario: tasks, charging stations, the drone model, weights and rules; TOML io.

A scenario file has the format ``mctp.scenario/1`` (see the README). Every value is
validated when it is read, and a bad one gives one line naming the file, the field and
the entity, for example::

    scenario.toml: tasks[3] (id 'i4'): work_s must be >= 0, got -5
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import UnionType
from typing import Any, Union, get_args, get_origin, get_type_hints

from mctp.errors import InputError, closest_hint
from mctp.geometry.city import City
from mctp.toml_io import load_toml

SCENARIO_FORMAT = "mctp.scenario/1"

Xyz = tuple[float, float, float]


def _require(ok: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``ok``."""
    if not ok:
        raise InputError(message)


def _positive(obj: object, *names: str) -> None:
    """Check that the named float attributes of ``obj`` are finite and > 0."""
    for name in names:
        value = getattr(obj, name)
        _require(math.isfinite(value), f"{name} must be a finite number, got {value}")
        _require(value > 0, f"{name} must be > 0, got {value:g}")


def _non_negative(obj: object, *names: str) -> None:
    """Check that the named float attributes of ``obj`` are finite and >= 0."""
    for name in names:
        value = getattr(obj, name)
        _require(math.isfinite(value), f"{name} must be a finite number, got {value}")
        _require(value >= 0, f"{name} must be >= 0, got {value:g}")


def _check_xyz(xyz: Xyz) -> None:
    _require(len(xyz) == 3, f"xyz must have 3 numbers, got {len(xyz)}")
    _require(all(math.isfinite(v) for v in xyz), f"xyz must be finite, got {list(xyz)}")
    _require(xyz[2] >= 0, f"xyz height must be >= 0, got {xyz[2]:g}")


@dataclass(frozen=True)
class Task:
    """A task: a point in 3D where a drone works for ``work_s`` seconds."""

    id: str
    xyz: Xyz
    work_s: float = 30.0

    def __post_init__(self) -> None:
        _require(bool(self.id), "id must not be empty")
        _check_xyz(self.xyz)
        _non_negative(self, "work_s")


@dataclass(frozen=True)
class Station:
    """A charging station; ``xyz`` is the hover point above its rooftop pad."""

    id: str
    xyz: Xyz

    def __post_init__(self) -> None:
        _require(bool(self.id), "id must not be empty")
        _check_xyz(self.xyz)


@dataclass(frozen=True)
class UavModel:
    """The drone type; defaults are DJI's Phantom 2 (paper, Table 3).

    ``endurance_s`` bounds every sortie (take-off to landing: flight, work and holding)
    and ``swap_s`` is the time to swap the battery at a station.
    """

    v_horizontal: float = 15.0
    v_up: float = 6.0
    v_down: float = 2.0
    mass_kg: float = 1.0
    thrust_min_n: float = 9.0
    thrust_max_n: float = 16.0
    endurance_s: float = 1800.0
    swap_s: float = 60.0

    def __post_init__(self) -> None:
        _positive(self, "v_horizontal", "v_up", "v_down", "mass_kg", "thrust_max_n",
                  "endurance_s")
        _non_negative(self, "thrust_min_n", "swap_s")
        weight = self.mass_kg * 9.81
        _require(self.thrust_max_n > weight,
                 f"thrust_max_n must exceed the weight {weight:.2f} N, got {self.thrust_max_n:g}")
        _require(self.thrust_min_n < weight,
                 f"thrust_min_n must be below the weight {weight:.2f} N, got {self.thrust_min_n:g}")


@dataclass(frozen=True)
class ObjectiveWeights:
    """Weights of F = q1 f1 + q2 f2 + q3 f3 + q4 f4 (on normalised objectives)."""

    q1: float = 0.05
    q2: float = 1.0
    q3: float = 1.0
    q4: float = 1.0

    def __post_init__(self) -> None:
        _non_negative(self, "q1", "q2", "q3", "q4")


@dataclass(frozen=True)
class ConflictRules:
    """When two drones conflict.

    ``shape = "sphere"`` is the paper's rule (b): closer than ``separation_m`` in 3D.
    ``shape = "cylinder"`` uses ``separation_m`` horizontally and
    ``vertical_separation_m`` vertically. ``mode`` is ``"exact"`` (continuous time) or
    ``"grid"`` (the paper's ``dt_s`` steps).
    """

    separation_m: float = 20.0
    dt_s: float = 10.0
    mode: str = "exact"
    shape: str = "sphere"
    vertical_separation_m: float = 10.0

    def __post_init__(self) -> None:
        _positive(self, "separation_m", "dt_s", "vertical_separation_m")
        modes = ("exact", "grid")
        _require(self.mode in modes,
                 f"mode must be one of {', '.join(modes)}, got '{self.mode}'"
                 + closest_hint(self.mode, modes))
        shapes = ("sphere", "cylinder")
        _require(self.shape in shapes,
                 f"shape must be one of {', '.join(shapes)}, got '{self.shape}'"
                 + closest_hint(self.shape, shapes))


@dataclass(frozen=True)
class NetworkSettings:
    """How the control network is laid around the buildings.

    Control points sit at the building corners pushed out by ``margin_m +
    corner_offset_m``, on altitude layers ``layer_step_m`` apart from
    ``min_altitude_m`` up to the roofs, plus a roof-clearance layer. Links join each
    point to its ``neighbours`` nearest points (within ``radius_m``) on its own and the
    adjacent layers; terminals link to everything within ``radius_m``. Links keep
    ``margin_m`` of clearance from every building.
    """

    margin_m: float = 5.0
    corner_offset_m: float = 2.0
    layer_step_m: float = 10.0
    min_altitude_m: float = 10.0
    edge_spacing_m: float = 30.0
    neighbours: int = 40
    radius_m: float = 300.0
    terminal_neighbours: int = 250

    def __post_init__(self) -> None:
        _positive(self, "margin_m", "layer_step_m", "min_altitude_m", "radius_m")
        _non_negative(self, "corner_offset_m", "edge_spacing_m")
        _require(self.neighbours >= 1, f"neighbours must be >= 1, got {self.neighbours}")
        _require(self.terminal_neighbours >= 1,
                 f"terminal_neighbours must be >= 1, got {self.terminal_neighbours}")


@dataclass(frozen=True)
class Fleet:
    """How many drones may fly: ``min_uavs`` to ``max_uavs`` (``None``: one per station).

    Each station holds one drone, so neither bound may exceed the stations (checked by
    :class:`Scenario`).
    """

    min_uavs: int = 1
    max_uavs: int | None = None

    def __post_init__(self) -> None:
        _require(self.min_uavs >= 1, f"min_uavs must be >= 1, got {self.min_uavs}")
        _require(self.max_uavs is None or self.max_uavs >= self.min_uavs,
                 f"max_uavs = {self.max_uavs} is below min_uavs = {self.min_uavs}")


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

    def __post_init__(self) -> None:
        object.__setattr__(self, "stations", tuple(self.stations))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        _require(len(self.stations) > 0, f"{self.source}: stations: at least one is needed")
        _require(len(self.tasks) > 0, f"{self.source}: tasks: at least one is needed")
        m, n = len(self.stations), len(self.tasks)
        for name in ("min_uavs", "max_uavs"):
            value = getattr(self.fleet, name)
            _require(value is None or value <= m,
                     f"{self.source}: fleet: {name} = {value} is more than the {m} stations "
                     "(one drone each)")
        _require(self.fleet.min_uavs <= n,
                 f"{self.source}: fleet: min_uavs = {self.fleet.min_uavs} is more than the "
                 f"{n} tasks (each flying drone serves one)")
        seen: dict[str, str] = {}
        for kind, items in (("stations", self.stations), ("tasks", self.tasks)):
            for k, item in enumerate(items):
                where = f"{self.source}: {kind}[{k}] (id '{item.id}')"
                _require(item.id not in seen,
                         f"{where}: id is used twice (also {seen.get(item.id)})")
                seen[item.id] = f"{kind}[{k}]"

    @property
    def terminals(self) -> tuple[Station | Task, ...]:
        """Stations first, then tasks: the nodes that the flight data connect."""
        return self.stations + self.tasks

    @property
    def terminal_ids(self) -> tuple[str, ...]:
        """Ids of :attr:`terminals` in the same order."""
        return tuple(t.id for t in self.terminals)

    def check_against_city(self) -> None:
        """Raise :class:`InputError` for a terminal inside a building, within the network's
        safety margin of one (``network.margin_m``), or out of bounds."""
        from mctp.plausibility import in_degree_box

        margin = self.network.margin_m
        for kind, items in (("stations", self.stations), ("tasks", self.tasks)):
            for k, item in enumerate(items):
                where = f"{self.source}: {kind}[{k}] (id '{item.id}')"
                x, y, z = item.xyz
                x0, y0, x1, y1 = self.city.bounds
                degrees = (" (it looks like longitude/latitude degrees; the city is in metres)"
                           if in_degree_box(x, y) else "")
                _require(x0 <= x <= x1 and y0 <= y <= y1,
                         f"{where}: xyz {list(item.xyz)} is outside the city's bounds "
                         f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}]{degrees}")
                hit = self.city.building_at(item.xyz)
                _require(hit is None, f"{where}: xyz {list(item.xyz)} is inside building '{hit}'")
                hit = self.city.building_at(item.xyz, margin)
                _require(hit is None,
                         f"{where}: xyz {list(item.xyz)} is within the {margin:g} m safety "
                         f"margin (network.margin_m) of building '{hit}'")


# ---------------------------------------------------------------- reading TOML tables


def _coerce(value: Any, hint: Any, name: str) -> Any:
    """Convert a TOML value to the field type ``hint`` or raise a short message."""
    origin = get_origin(hint)
    if origin in (Union, UnionType):
        options = [a for a in get_args(hint) if a is not type(None)]
        return _coerce(value, options[0], name)
    if hint is float:
        _require(isinstance(value, int | float) and not isinstance(value, bool),
                 f"{name} must be a number, got {value!r}")
        _require(math.isfinite(value), f"{name} must be a finite number, got {value}")
        return float(value)
    if hint is int:
        _require(isinstance(value, int) and not isinstance(value, bool),
                 f"{name} must be an integer, got {value!r}")
        return value
    if hint is str:
        _require(isinstance(value, str), f"{name} must be a string, got {value!r}")
        return value
    if origin is tuple:
        _require(isinstance(value, list) and len(value) == 3,
                 f"{name} must be a list of 3 numbers, got {value!r}")
        return tuple(_coerce(v, float, name) for v in value)
    raise TypeError(f"unsupported field type {hint!r}")  # pragma: no cover - programming error


def read_table(table: Any, cls: type, where: str) -> Any:
    """Build the dataclass ``cls`` from a TOML table, naming ``where`` in any error.

    Unknown keys are refused with the closest known one suggested; missing required
    fields and wrong types are named.
    """
    _require(isinstance(table, dict), f"{where}: must be a table, got {table!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        _require(key in fields, f"{where}: unknown key '{key}'" + closest_hint(key, fields))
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
             "stations", "tasks")


def _entities(doc: dict, key: str, cls: type, where: str) -> list:
    items = doc.get(key, [])
    _require(isinstance(items, list), f"{where}: {key} must be an array of tables ([[{key}]])")
    out = []
    for k, item in enumerate(items):
        ident = item.get("id") if isinstance(item, dict) else None
        label = f"{where}: {key}[{k}]" + (f" (id '{ident}')" if isinstance(ident, str) else "")
        out.append(read_table(item, cls, label))
    return out


def load_scenario(path: str | Path, plausibility: bool = True) -> Scenario:
    """Read a ``mctp.scenario/1`` TOML file and the city it names.

    With ``plausibility`` (the default) the checks of :mod:`mctp.plausibility` run too:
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
        _require(key in _TOP_KEYS, f"{where}: unknown key '{key}'" + closest_hint(key, _TOP_KEYS))
    fmt = doc.get("format")
    _require(fmt == SCENARIO_FORMAT,
             f"{where}: format must be '{SCENARIO_FORMAT}', got {fmt!r}")
    name = doc.get("name", path.stem)
    _require(isinstance(name, str), f"{where}: name must be a string, got {name!r}")
    city_table = doc.get("city")
    _require(isinstance(city_table, dict) and isinstance(city_table.get("file"), str),
             f"{where}: city: missing required field 'file' (the city GeoJSON)")
    for key in city_table:
        _require(key == "file", f"{where}: city: unknown key '{key}'" + closest_hint(key, ["file"]))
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
    )
    if plausibility:
        from mctp.plausibility import enforce

        enforce(scenario)
    scenario.check_against_city()
    return scenario


def scenario_to_dict(scenario: Scenario) -> dict:
    """The TOML document of ``scenario`` as a plain dict (``fleet`` only when set)."""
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
    for table in ("city", "uav", "objective", "conflicts", "network", "fleet"):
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
