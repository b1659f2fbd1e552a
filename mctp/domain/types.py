"""The plain scenario types below geometry: tasks, stations, the drone, weights, rules.

These are the core data that every layer may import (geometry included): frozen
dataclasses validated at construction, with no dependency on the city or any solver.
:mod:`mctp.scenario.definition` bundles them with a :class:`~mctp.geometry.city.buildings.City`
into a
:class:`~mctp.scenario.definition.Scenario` and reads and writes the TOML file; it re-exports them.

:func:`within` is the one conflict test of positions: every caller (exact forbidden
sets, grid sets, hovers, the state-time graph, the validator) uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError, closest_hint

Xyz = tuple[float, float, float]


def require(ok: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``ok``."""
    if not ok:
        raise InputError(message)


def check_positive(obj: object, *names: str) -> None:
    """Check that the named float attributes of ``obj`` are finite and > 0."""
    for name in names:
        value = getattr(obj, name)
        require(math.isfinite(value), f"{name} must be a finite number, got {value}")
        require(value > 0, f"{name} must be > 0, got {value:g}")


def check_non_negative(obj: object, *names: str) -> None:
    """Check that the named float attributes of ``obj`` are finite and >= 0."""
    for name in names:
        value = getattr(obj, name)
        require(math.isfinite(value), f"{name} must be a finite number, got {value}")
        require(value >= 0, f"{name} must be >= 0, got {value:g}")


def check_xyz(xyz: Xyz) -> None:
    require(len(xyz) == 3, f"xyz must have 3 numbers, got {len(xyz)}")
    require(all(math.isfinite(v) for v in xyz), f"xyz must be finite, got {list(xyz)}")
    require(xyz[2] >= 0, f"xyz height must be >= 0, got {xyz[2]:g}")


@dataclass(frozen=True)
class Task:
    """A task: a point in 3D where a drone works for ``work_s`` seconds."""

    id: str
    xyz: Xyz
    work_s: float = 30.0

    def __post_init__(self) -> None:
        require(bool(self.id), "id must not be empty")
        check_xyz(self.xyz)
        check_non_negative(self, "work_s")


@dataclass(frozen=True)
class Station:
    """A charging station; ``xyz`` is the hover point above its rooftop pad."""

    id: str
    xyz: Xyz

    def __post_init__(self) -> None:
        require(bool(self.id), "id must not be empty")
        check_xyz(self.xyz)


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
        check_positive(self, "v_horizontal", "v_up", "v_down", "mass_kg", "thrust_max_n",
                  "endurance_s")
        check_non_negative(self, "thrust_min_n", "swap_s")
        weight = self.mass_kg * 9.81
        require(self.thrust_max_n > weight,
                 f"thrust_max_n must exceed the weight {weight:.2f} N, got {self.thrust_max_n:g}")
        require(self.thrust_min_n < weight,
                 f"thrust_min_n must be below the weight {weight:.2f} N, got {self.thrust_min_n:g}")


@dataclass(frozen=True)
class ObjectiveWeights:
    """Weights of F = q1 f1 + q2 f2 + q3 f3 + q4 f4 (on normalised objectives)."""

    q1: float = 0.05
    q2: float = 1.0
    q3: float = 1.0
    q4: float = 1.0

    def __post_init__(self) -> None:
        check_non_negative(self, "q1", "q2", "q3", "q4")


@dataclass(frozen=True)
class ConflictRules:
    """When two drones conflict.

    ``shape = "sphere"`` is the paper's rule (b): within ``separation_m`` in 3D (the test
    is :func:`within`). ``shape = "cylinder"`` uses ``separation_m`` horizontally and
    ``vertical_separation_m`` vertically. ``mode`` is ``"exact"`` (continuous time) or
    ``"grid"`` (the paper's ``dt_s`` steps).

    ``time_buffer_s`` (default 0, the paper's rule) widens every forbidden set (leg-leg
    offsets, leg-hover windows, hover-hover and station stays) by that many seconds on
    both sides: a plan deconflicted under it stays separated whenever the relative timing
    error between any two drones' whole timelines is at most the buffer.
    """

    separation_m: float = 20.0
    dt_s: float = 10.0
    mode: str = "exact"
    shape: str = "sphere"
    vertical_separation_m: float = 10.0
    time_buffer_s: float = 0.0

    def __post_init__(self) -> None:
        check_positive(self, "separation_m", "dt_s", "vertical_separation_m")
        check_non_negative(self, "time_buffer_s")
        modes = ("exact", "grid")
        require(self.mode in modes,
                 f"mode must be one of {', '.join(modes)}, got '{self.mode}'"
                 + closest_hint(self.mode, modes))
        shapes = ("sphere", "cylinder")
        require(self.shape in shapes,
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

    ``detail_radius_m > 0`` builds a reduced network for large cities: beyond that
    distance (horizontally) from every terminal only each building's roof-clearance ring
    and the nodes above 90% of the roofs (plus the margin) are kept, and the network is
    the full network's subgraph on the kept nodes (every link between two of them, and
    no other). ``0`` (the default) builds the full network.
    """

    margin_m: float = 5.0
    corner_offset_m: float = 2.0
    layer_step_m: float = 10.0
    min_altitude_m: float = 10.0
    edge_spacing_m: float = 30.0
    neighbours: int = 40
    radius_m: float = 300.0
    terminal_neighbours: int = 250
    detail_radius_m: float = 0.0

    def __post_init__(self) -> None:
        check_positive(self, "margin_m", "layer_step_m", "min_altitude_m", "radius_m")
        check_non_negative(self, "corner_offset_m", "edge_spacing_m", "detail_radius_m")
        require(self.neighbours >= 1, f"neighbours must be >= 1, got {self.neighbours}")
        require(self.terminal_neighbours >= 1,
                 f"terminal_neighbours must be >= 1, got {self.terminal_neighbours}")


@dataclass(frozen=True)
class FlightDataSettings:
    """Which legs sparse flight data builds up front (scenarios above 100 terminals).

    Each terminal's legs to and from its ``nearest`` nearest terminals, and each task's
    legs to and from its ``station_nearest`` nearest stations, are built (nearest by the
    straight-line flight time); every other leg is a calibrated estimate until a plan
    uses it, when it is built (:meth:`mctp.geometry.legs.flight_data.FlightData.compute`).
    Larger values build more legs up front: slower, and the search sees fewer estimates.
    ``None`` (the default): by the number of tasks, 10 and 3 up to 200 tasks, 20 and 5
    above (:data:`mctp.geometry.legs.flight_data.SPARSE_SIZES`).
    """

    nearest: int | None = None
    station_nearest: int | None = None

    def __post_init__(self) -> None:
        for name in ("nearest", "station_nearest"):
            value = getattr(self, name)
            if value is None:
                continue
            require(isinstance(value, int) and not isinstance(value, bool),
                     f"{name} must be an integer, got {value!r}")
            require(value >= 1, f"{name} must be >= 1, got {value}")


@dataclass(frozen=True)
class Fleet:
    """How many drones may fly: ``min_uavs`` to ``max_uavs`` (``None``: one per station).

    Each station holds one drone, so neither bound may exceed the stations (checked by
    :class:`Scenario`).
    """

    min_uavs: int = 1
    max_uavs: int | None = None

    def __post_init__(self) -> None:
        require(self.min_uavs >= 1, f"min_uavs must be >= 1, got {self.min_uavs}")
        require(self.max_uavs is None or self.max_uavs >= self.min_uavs,
                 f"max_uavs = {self.max_uavs} is below min_uavs = {self.min_uavs}")


def within(delta, rules: ConflictRules):
    """Whether relative positions ``delta`` (``(..., 3)``, metres) are in conflict.

    The rule is *within* the separation, tangential contact included (``<=``): for
    ``shape = "sphere"`` ``|delta| <= separation_m``; for ``"cylinder"`` the horizontal
    distance ``<= separation_m`` and ``|dz| <= vertical_separation_m``. ``<=`` rather
    than ``<`` because the exact forbidden offsets are closed sets (the projection of
    the closed region ``|p + q s|^2 <= r^2``; the lower level keeps every departure a
    margin outside them), so the validator, the grid and the hover tests must count
    contact at exactly the separation too, or they would disagree with the exact sets
    at that one distance; and a plan that passes ``<=`` passes ``<``. Returns a bool
    array of shape ``delta.shape[:-1]`` (a plain bool for one vector).
    """
    d = np.asarray(delta, dtype=float)
    if rules.shape == "cylinder":
        out = (np.hypot(d[..., 0], d[..., 1]) <= rules.separation_m) & (
            np.abs(d[..., 2]) <= rules.vertical_separation_m)
    else:
        out = np.sqrt(np.hypot(d[..., 0], d[..., 1]) ** 2 + d[..., 2] ** 2) <= rules.separation_m
    return bool(out) if out.ndim == 0 else out
