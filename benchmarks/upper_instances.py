"""The upper-level quality instance set, built once and cached on disk.

Instances (names as ``upper_quality.py --instances`` takes them):

- ``pv-q0.05``, ``pv-q0.5``: paper-virtual (50 tasks, 10 stations), q1 = 0.05 and 0.5;
- ``rs20``: real-city-scale, 20 tasks, 5 stations, q1 = 0.05 (issue 15's table);
- ``rs200``: real-city-scale, 200 tasks, 20 stations, q1 = 0.05;
- ``euclid200``, ``euclid500``, ``euclid1000``: the real-scale preset's tasks and p-median
  stations (seed 1, stations = tasks / 10) with flight data from a straight-line model
  fitted on ``rs200``'s built legs (distance 1.006 d + 2.7 m, time 0.0674 d + 1.74 s plus
  the climb and descent asymmetry): the upper level at city scale without building the
  legs (issue 11: the GA's scaling is measured on these);
- ``rand8-1`` .. ``rand8-10``: random 8-task, 3-station instances (1 km square, 10 m/s,
  work 10-60 s, no endurance limit, q1 = 0.05), the seed being the instance number; small
  enough for the MILP to prove optima.

The geometry of the scenario instances (network and flight data) takes seconds to
minutes, so each :class:`~mctp.models.upper.AllocationProblem` is saved as an ``.npz``
under ``MCTP_UPPER_CACHE`` (default ``/tmp/mctp_upper_instances``) and read back from
there. Run ``python benchmarks/upper_instances.py [NAMES...]`` to build the cache.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from mctp.models.upper import AllocationProblem
from mctp.scenario.definition import ObjectiveWeights

CACHE = Path(os.environ.get("MCTP_UPPER_CACHE", "/tmp/mctp_upper_instances"))

RANDOM8 = tuple(f"rand8-{k}" for k in range(1, 11))
EUCLID = ("euclid200", "euclid500", "euclid1000")
INSTANCES = ("pv-q0.05", "pv-q0.5", "rs20", *RANDOM8, "rs200", *EUCLID)


def random_problem(seed: int, n_tasks: int = 8, n_stations: int = 3) -> AllocationProblem:
    """Random points in a 1 km square, 10 m/s, work 10-60 s, no endurance, q1 = 0.05."""
    rng = np.random.default_rng(seed)
    m, n = n_stations, n_tasks
    xy = rng.uniform(0.0, 1000.0, (m + n, 2))
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    work = rng.uniform(10.0, 60.0, n)
    return AllocationProblem(
        station_ids=tuple(f"s{k}" for k in range(m)), task_ids=tuple(f"t{k}" for k in range(n)),
        distance_m=dist, time_s=dist / 10.0, work_s=work, endurance_s=math.inf, swap_s=30.0,
        weights=ObjectiveWeights(q1=0.05, q2=1.0, q3=1.0, q4=0.0))


def euclid_problem(n_tasks: int, n_stations: int, seed: int = 1) -> AllocationProblem:
    """The real-scale preset's terminals with straight-line flight data (see above)."""
    from mctp.scenario.presets import real_scale

    scenario = real_scale(seed=seed, n_tasks=n_tasks, n_stations=n_stations)
    xyz = np.array([s.xyz for s in scenario.stations] + [t.xyz for t in scenario.tasks])
    d = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    dz = xyz[None, :, 2] - xyz[:, None, 2]  # climb of the leg a -> b
    uav = scenario.uav
    asym = 0.5 * (np.maximum(dz, 0.0) / uav.v_up + np.maximum(-dz, 0.0) / uav.v_down)
    off = d > 0
    dist = np.where(off, 1.006 * d + 2.7, 0.0)
    time_s = np.where(off, 0.0674 * d + 1.74 + asym, 0.0)
    return AllocationProblem.from_flight_data(
        scenario, type("Matrices", (), {"distance_m": dist, "time_s": time_s}))


def _scenario_problem(name: str) -> AllocationProblem:
    from mctp.pipeline.geometry import flight_data_for
    from mctp.scenario.presets import paper_virtual, real_scale

    if name.startswith("pv-q"):
        scenario = paper_virtual()
        q1 = float(name[4:])
        scenario = dataclasses.replace(
            scenario, objective=dataclasses.replace(scenario.objective, q1=q1))
    elif name == "rs20":
        scenario = real_scale(n_tasks=20, n_stations=5)
    elif name == "rs200":
        scenario = real_scale(n_tasks=200, n_stations=20)
    else:
        raise KeyError(name)
    return AllocationProblem.from_flight_data(scenario, flight_data_for(scenario))


def save_problem(problem: AllocationProblem, path: Path) -> None:
    """An AllocationProblem as an ``.npz`` (arrays plus a JSON header)."""
    w = problem.weights
    header = {"station_ids": problem.station_ids, "task_ids": problem.task_ids,
              "endurance_s": problem.endurance_s, "swap_s": problem.swap_s,
              "weights": [w.q1, w.q2, w.q3, w.q4], "min_uavs": problem.min_uavs,
              "max_uavs": problem.max_uavs, "closed": problem.closed}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, distance_m=problem.distance_m, time_s=problem.time_s,
             work_s=problem.work_s, header=np.array(json.dumps(header)))
    tmp.replace(path)


def load_problem(path: Path) -> AllocationProblem:
    """The AllocationProblem :func:`save_problem` wrote."""
    with np.load(path) as z:
        h = json.loads(str(z["header"]))
        q1, q2, q3, q4 = h["weights"]
        return AllocationProblem(
            station_ids=tuple(h["station_ids"]), task_ids=tuple(h["task_ids"]),
            distance_m=z["distance_m"], time_s=z["time_s"], work_s=z["work_s"],
            endurance_s=float(h["endurance_s"]), swap_s=float(h["swap_s"]),
            weights=ObjectiveWeights(q1=q1, q2=q2, q3=q3, q4=q4), min_uavs=h["min_uavs"],
            max_uavs=h["max_uavs"], closed=h["closed"])


def instance(name: str) -> AllocationProblem:
    """The instance called ``name`` (built, or read from the cache)."""
    if name.startswith("rand8-"):
        return random_problem(int(name.split("-")[1]))
    path = CACHE / f"{name}.npz"
    if name.startswith("euclid") and not path.exists():
        n = int(name[len("euclid"):])
        save_problem(euclid_problem(n, n // 10), path)
    path = CACHE / f"{name}.npz"
    if path.exists():
        return load_problem(path)
    problem = _scenario_problem(name)
    save_problem(problem, path)
    return problem


if __name__ == "__main__":
    for name in sys.argv[1:] or INSTANCES:
        t0 = time.perf_counter()
        p = instance(name)
        print(json.dumps({"instance": name, "tasks": p.n_tasks, "stations": p.n_stations,
                          "s": round(time.perf_counter() - t0, 1)}), flush=True)
