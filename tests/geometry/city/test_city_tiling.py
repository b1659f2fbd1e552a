"""Tiled cities: copies offset by the city's extent, ids kept apart, bounds joined."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from mctp.errors import InputError
from mctp.geometry.city.presets import virtual_city
from mctp.geometry.city.tiling import tile_city


def test_tiles_are_shifted_copies_side_by_side():
    city = virtual_city(7)
    big = tile_city(city, 3, 2)
    x0, y0, x1, y1 = city.bounds
    w, h = x1 - x0, y1 - y0
    assert len(big) == 6 * len(city)
    assert big.bounds == pytest.approx((x0, y0, x0 + 3 * w, y0 + 2 * h))
    assert big.area_km2 == pytest.approx(6 * city.area_km2)
    assert len(set(big.ids)) == len(big.ids)
    k = big.ids.index(f"{city.ids[5]}@2,1")
    moved = shapely.transform(city.footprints[5], lambda xy: xy + np.array([2 * w, h]))
    assert shapely.equals_exact(big.footprints[k], moved, tolerance=1e-9)
    assert big.heights_m[k] == city.heights_m[5]
    # tiles do not overlap: the copies' buildings keep apart as in the original
    assert shapely.union_all(np.array(big.footprints, dtype=object)).area == pytest.approx(
        6 * shapely.union_all(np.array(city.footprints, dtype=object)).area)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_tile_counts_are_refused(bad):
    with pytest.raises(InputError, match="nx"):
        tile_city(virtual_city(7), bad, 1)
