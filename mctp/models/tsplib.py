"""TSPLIB instances as the degenerate upper level: one depot, closed tours, no endurance.

Node 1 is the depot; ``uavs`` drones all start and end there (the model gets one depot
copy per drone, each holding one drone), every other node is a task with zero work.
``minsum`` minimises the total tour length (F = f2), ``minmax`` the longest tour
(F = f3, times equal to distances), and, as mTSPLib defines it, every tour is non-empty.
Distances are TSPLIB's EUC_2D rule (``nint`` of the Euclidean distance) or real-valued.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mctp.domain.types import ObjectiveWeights
from mctp.errors import InputError
from mctp.models.upper import AllocationPlan, AllocationProblem


@dataclass(frozen=True)
class TsplibInstance:
    """Name and node coordinates of a TSPLIB file (node ``k + 1`` at ``coords[k]``)."""

    name: str
    coords: np.ndarray


def read_tsplib(path: str | Path) -> TsplibInstance:
    """Read a TSPLIB ``.tsp`` file with EUC_2D coordinates."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    header: dict[str, str] = {}
    coords: list[tuple[float, float]] = []
    in_coords = False
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if not text or text == "EOF":
            continue
        if text.startswith("NODE_COORD_SECTION"):
            in_coords = True
            continue
        if in_coords:
            parts = text.split()
            try:
                coords.append((float(parts[1]), float(parts[2])))
            except (IndexError, ValueError):
                raise InputError(f"{path.name}: line {number}: expected 'id x y', got "
                                 f"'{text}'") from None
        elif ":" in text:
            key, value = text.split(":", 1)
            header[key.strip().upper()] = value.strip()
    kind = header.get("EDGE_WEIGHT_TYPE", "")
    if kind != "EUC_2D":
        raise InputError(f"{path.name}: EDGE_WEIGHT_TYPE must be EUC_2D, got '{kind}'")
    if len(coords) < 2:
        raise InputError(f"{path.name}: NODE_COORD_SECTION has fewer than 2 nodes")
    return TsplibInstance(header.get("NAME", path.stem), np.array(coords))


def distance_matrix(coords: np.ndarray, rule: str) -> np.ndarray:
    """Pairwise distances: ``tsplib`` (EUC_2D, rounded to the nearest integer) or ``euclidean``."""
    d = np.linalg.norm(coords[:, None, :] - coords[None, :, :], axis=2)
    if rule == "tsplib":
        return np.floor(d + 0.5)
    if rule == "euclidean":
        return d
    raise InputError(f"distances must be 'tsplib' or 'euclidean', got '{rule}'")


def tsplib_problem(instance: TsplibInstance, uavs: int, objective: str,
                   distances: str) -> AllocationProblem:
    """The upper level of a TSPLIB instance with ``uavs`` drones at depot 1."""
    if uavs < 1 or uavs >= len(instance.coords):
        raise InputError(f"--uavs must be in 1..{len(instance.coords) - 1}, got {uavs}")
    d = distance_matrix(instance.coords, distances)
    idx = np.r_[np.zeros(uavs, dtype=int), np.arange(1, len(instance.coords))]
    full = d[np.ix_(idx, idx)]
    if objective == "minsum":
        weights, min_uavs = ObjectiveWeights(q1=0.0, q2=1.0, q3=0.0, q4=0.0), 1
    elif objective == "minmax":
        weights, min_uavs = ObjectiveWeights(q1=0.0, q2=0.0, q3=1.0, q4=0.0), uavs
    else:
        raise InputError(f"--objective must be minsum or minmax, got '{objective}'")
    return AllocationProblem(
        station_ids=tuple(f"depot{k + 1}" for k in range(uavs)),
        task_ids=tuple(str(k + 1) for k in range(1, len(instance.coords))),
        distance_m=full, time_s=full, work_s=np.zeros(len(instance.coords) - 1),
        weights=weights, min_uavs=min_uavs, max_uavs=uavs, closed=True)


def tsplib_answer(problem: AllocationProblem, plan: AllocationPlan, objective: str) -> dict:
    """``{"objective": v, "routes": [[1, ..., 1], ...]}`` with the file's node numbers."""
    m = problem.n_stations
    routes, lengths = [], []
    for route in plan.routes:
        nodes = [1] + [int(problem.task_ids[v - m]) for v in route.stops if v >= m] + [1]
        chain = [route.start, *[v for v in route.stops if v >= m], route.end]
        lengths.append(float(sum(problem.distance_m[a, b] for a, b in zip(chain[:-1], chain[1:],
                                                                          strict=True))))
        routes.append(nodes)
    value = sum(lengths) if objective == "minsum" else max(lengths)
    return {"objective": round(value, 6), "routes": routes}
