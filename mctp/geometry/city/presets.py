"""Seeded synthetic cities: the paper's virtual city and a real-city-scale one.

``virtual``: 1 km x 1 km with 67 non-overlapping buildings, footprints 30-60 m a side and
50-60 m tall (paper, section 4.1.1), one building per block of a 9 x 9 street grid so that
streets run between them.

``real-scale``: a city the size of Chongqing's Yuzhong peninsula (paper, section 4.1.2:
12.4 km2, 1,497 buildings): 4 km x 3 km, 1,500 buildings on a street grid with varied
footprints (15-70 m, some rotated, some L-shaped) and heights (log-normal, median 35 m,
8-220 m), taller towards a centre as in a real business district.
"""

from __future__ import annotations

import numpy as np
from shapely import affinity
from shapely.geometry import Polygon, box

from mctp.errors import InputError
from mctp.geometry.city.buildings import City

PRESETS = ("virtual", "real-scale")


def virtual_city(seed: int = 7, n_buildings: int = 67, size_m: float = 1000.0,
                 blocks: int = 9) -> City:
    """The paper's virtual city: ``n_buildings`` on a ``blocks`` x ``blocks`` grid.

    Parameters
    ----------
    seed
        Seed of the random footprints, positions and heights.
    n_buildings
        How many of the grid's blocks hold a building.
    size_m
        Side of the square city.
    blocks
        Blocks per side; a block is ``size_m / blocks`` wide (111 m for the default),
        so a 60 m building leaves streets of at least 50 m.
    """
    if n_buildings > blocks * blocks:
        raise InputError(f"virtual city: {n_buildings} buildings do not fit "
                         f"{blocks}x{blocks} blocks")
    rng = np.random.default_rng(seed)
    pitch = size_m / blocks
    cells = rng.choice(blocks * blocks, size=n_buildings, replace=False)
    footprints = []
    for cell in np.sort(cells):
        row, col = divmod(int(cell), blocks)
        w, d = rng.uniform(30.0, 60.0, size=2)
        slack_x, slack_y = (pitch - w) / 2 - 5.0, (pitch - d) / 2 - 5.0
        cx = (col + 0.5) * pitch + rng.uniform(-slack_x, slack_x)
        cy = (row + 0.5) * pitch + rng.uniform(-slack_y, slack_y)
        footprints.append(box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2))
    heights = rng.uniform(50.0, 60.0, size=n_buildings)
    return City.from_footprints(footprints, heights, bounds=(0.0, 0.0, size_m, size_m),
                                name="virtual")


def _l_shape(w: float, d: float, cut: float) -> Polygon:
    """An L-shaped footprint in a w x d box with the top-right corner cut by ``cut``."""
    return Polygon([(0, 0), (w, 0), (w, d * (1 - cut)), (w * (1 - cut), d * (1 - cut)),
                    (w * (1 - cut), d), (0, d)])


def real_scale_city(seed: int = 7, n_buildings: int = 1500, width_m: float = 4000.0,
                    depth_m: float = 3000.0, pitch_m: float = 85.0) -> City:
    """A real-city-scale preset: ``n_buildings`` over ``width_m`` x ``depth_m``.

    Parameters
    ----------
    seed
        Seed of everything random.
    n_buildings
        Number of buildings, one per occupied block.
    width_m, depth_m
        Extent of the city.
    pitch_m
        Block pitch of the street grid; a block holds one building of at most
        ``pitch_m - 15`` m a side.
    """
    rng = np.random.default_rng(seed)
    nx, ny = int(width_m // pitch_m), int(depth_m // pitch_m)
    if n_buildings > nx * ny:
        raise InputError(f"real-scale city: {n_buildings} buildings do not fit {nx}x{ny} blocks")
    cells = np.sort(rng.choice(nx * ny, size=n_buildings, replace=False))
    centre = np.array([width_m * 0.55, depth_m * 0.45])
    footprints, heights = [], []
    for cell in cells:
        row, col = divmod(int(cell), nx)
        base = np.array([(col + 0.5) * pitch_m, (row + 0.5) * pitch_m])
        size_max = pitch_m - 15.0
        w, d = rng.uniform(15.0, size_max, size=2)
        shape = _l_shape(w, d, rng.uniform(0.3, 0.5)) if rng.random() < 0.2 else box(0, 0, w, d)
        shape = affinity.translate(shape, -w / 2, -d / 2)
        angle = rng.uniform(-30.0, 30.0) if rng.random() < 0.3 else 0.0
        shape = affinity.rotate(shape, angle, origin=(0, 0))
        # keep the rotated footprint inside its block
        x0, y0, x1, y1 = shape.bounds
        scale = min(1.0, size_max / max(x1 - x0, y1 - y0))
        shape = affinity.scale(shape, scale, scale, origin=(0, 0))
        shape = affinity.translate(shape, *base)
        footprints.append(shape)
        dist = np.linalg.norm(base - centre) / np.hypot(width_m, depth_m)
        median = 60.0 * np.exp(-3.0 * dist) + 15.0
        heights.append(float(np.clip(rng.lognormal(np.log(median), 0.45), 8.0, 220.0)))
    return City.from_footprints(footprints, heights, bounds=(0.0, 0.0, width_m, depth_m),
                                name="real-scale")


def city_preset(name: str, seed: int = 7) -> City:
    """The preset city called ``name`` (one of :data:`PRESETS`)."""
    if name == "virtual":
        return virtual_city(seed)
    if name == "real-scale":
        return real_scale_city(seed)
    raise InputError(f"unknown city preset '{name}'; choose from: {', '.join(PRESETS)}")
