"""Built-in scenarios: the paper's virtual city case and a real-city-scale one.

``paper-virtual`` (paper, section 4.1.1): the virtual city, 50 tasks in free space at
varied heights (30-70 m in 5 m steps, monitoring points around 50 m), 30 s of work each,
and 10 charging stations chosen by p-median among the rooftop candidate sites (one per
building, the hover point above the roof's centre).

``real-scale`` (paper, section 4.1.2): the real-city-scale preset with 20 tasks and 5
stations, a 30 min endurance.

``busy-virtual``: the paper's virtual city with traffic in which conflicts are the rule
(200 tasks, 20 p-median stations, 50 m separation and a 10 s temporal buffer), so that the
lower level has work to do. At 30 m the GA's plans show only a handful of conflicts
before holding (4 for seed 1); at 50 m about 30.
"""

from __future__ import annotations

import numpy as np
import shapely

from mctp.errors import InputError
from mctp.geometry.city import City
from mctp.geometry.city_presets import real_scale_city, virtual_city
from mctp.models.p_median import solve_p_median
from mctp.scenario import ConflictRules, NetworkSettings, Scenario, Station, Task

SCENARIO_PRESETS = ("paper-virtual", "real-scale", "busy-virtual")

#: Tasks keep at least this far from every building, beyond the network's margin.
TASK_CLEARANCE_M = 10.0


def rooftop_sites(city: City, margin_m: float) -> np.ndarray:
    """Candidate station sites (n, 3): above each roof's centre, clear by the margin."""
    centres = shapely.get_coordinates(
        shapely.point_on_surface(np.array(city.footprints, dtype=object)))
    z = city.heights_m + margin_m + 1.0
    return np.column_stack([centres, z])


def free_space_points(city: City, n: int, rng: np.random.Generator, clearance_m: float,
                      heights_m: np.ndarray, min_spacing_m: float) -> np.ndarray:
    """``n`` random points in free space, ``clearance_m`` from buildings, spaced apart."""
    x0, y0, x1, y1 = city.bounds
    edge = clearance_m + 20.0
    points = np.empty((n, 3))
    count = 0
    for _ in range(200):
        cand = np.column_stack([
            rng.uniform(x0 + edge, x1 - edge, 4 * n),
            rng.uniform(y0 + edge, y1 - edge, 4 * n),
            rng.choice(heights_m, 4 * n),
        ])
        cand = cand[city.points_clear(cand, clearance_m)]
        for p in cand:
            if count == 0 or np.linalg.norm(points[:count] - p, axis=1).min() >= min_spacing_m:
                points[count] = p
                count += 1
                if count == n:
                    return points
    raise InputError(f"{city.name}: cannot place {n} points in free space")


def _build(name: str, city: City, n_tasks: int, n_stations: int, seed: int,
           work_s: float, network: NetworkSettings) -> Scenario:
    rng = np.random.default_rng(seed)
    heights = np.arange(30.0, 71.0, 5.0)
    tasks_xyz = free_space_points(city, n_tasks, rng, network.margin_m + TASK_CLEARANCE_M,
                                  heights, min_spacing_m=30.0)
    sites = rooftop_sites(city, network.margin_m)
    dist = np.linalg.norm(tasks_xyz[:, None, :] - sites[None, :, :], axis=2)
    chosen = solve_p_median(dist, n_stations)
    stations = tuple(Station(f"s{k + 1}", tuple(map(float, np.round(sites[j], 2))))
                     for k, j in enumerate(chosen))
    tasks = tuple(Task(f"i{k + 1}", tuple(map(float, np.round(p, 2))), work_s)
                  for k, p in enumerate(tasks_xyz))
    return Scenario(name=name, city=city, stations=stations, tasks=tasks, network=network,
                    city_file="city.geojson", source=name)


def paper_virtual(seed: int = 7) -> Scenario:
    """The paper-virtual scenario: virtual city, 50 tasks, 10 p-median stations."""
    return _build("paper-virtual", virtual_city(seed), 50, 10, seed, 30.0, NetworkSettings())


def real_scale(seed: int = 7, n_tasks: int = 20, n_stations: int = 5) -> Scenario:
    """The real-city-scale scenario: 1,500 buildings, ``n_tasks`` tasks, p-median stations."""
    settings = NetworkSettings(layer_step_m=20.0, edge_spacing_m=0.0, neighbours=24,
                               terminal_neighbours=120, radius_m=300.0)
    return _build("real-scale", real_scale_city(seed), n_tasks, n_stations, seed, 30.0,
                  settings)


def busy_virtual(seed: int = 7, n_tasks: int = 200, n_stations: int = 20,
                 separation_m: float = 50.0, time_buffer_s: float = 10.0) -> Scenario:
    """Busy airspace over the virtual city: ``n_tasks`` tasks, ``n_stations`` stations,
    ``separation_m`` and a ``time_buffer_s`` temporal buffer (see the module notes)."""
    import dataclasses

    scenario = _build("busy-virtual", virtual_city(seed), n_tasks, n_stations, seed, 30.0,
                      NetworkSettings())
    return dataclasses.replace(scenario, conflicts=ConflictRules(
        separation_m=separation_m, time_buffer_s=time_buffer_s))


def scenario_preset(name: str, seed: int = 7) -> Scenario:
    """The built-in scenario called ``name`` (one of :data:`SCENARIO_PRESETS`)."""
    if name == "paper-virtual":
        return paper_virtual(seed)
    if name == "real-scale":
        return real_scale(seed)
    if name == "busy-virtual":
        return busy_virtual(seed)
    raise InputError(f"unknown scenario preset '{name}'; choose from: "
                     f"{', '.join(SCENARIO_PRESETS)}")
