"""Large test cities made by tiling a city: copies side by side, offset by its extent.

A real city's extract tiled ``nx`` x ``ny`` gives a large city with real street
patterns (the large-city benchmark tiles Helsinki's OSM extract): copy ``(i, j)`` is the
city shifted by ``i`` times the width and ``j`` times the height of its bounds, so the
tiles abut and the result covers ``nx * ny`` times the area.
"""

from __future__ import annotations

import numpy as np
import shapely

from mctp.errors import InputError
from mctp.geometry.city.buildings import City


def tile_city(city: City, nx: int, ny: int, name: str | None = None) -> City:
    """``city`` repeated ``nx`` times east and ``ny`` times north.

    Parameters
    ----------
    city
        The city to repeat.
    nx, ny
        Tiles along x and y (each >= 1).
    name
        The tiled city's name (default ``"<name>-<nx>x<ny>"``).

    Returns
    -------
    City
        Building ``k`` of tile ``(i, j)`` has id ``"<id>@<i>,<j>"``; the bounds are the
        tiles' bounds together. The copy is unreferenced (it is no real place).
    """
    for label, value in (("nx", nx), ("ny", ny)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise InputError(f"tile_city: {label} must be a whole number >= 1, got {value!r}")
    x0, y0, x1, y1 = city.bounds
    width, height = x1 - x0, y1 - y0
    base = np.array(city.footprints, dtype=object)
    footprints, heights, ids = [], [], []
    for i in range(nx):
        for j in range(ny):
            shift = np.array([i * width, j * height])
            footprints.extend(shapely.transform(base, lambda xy, s=shift: xy + s))
            heights.append(city.heights_m)
            ids.extend(f"{b}@{i},{j}" for b in city.ids)
    return City.from_footprints(footprints, np.concatenate(heights), ids,
                                bounds=(x0, y0, x0 + nx * width, y0 + ny * height),
                                name=name or f"{city.name}-{nx}x{ny}")
