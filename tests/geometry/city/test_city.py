"""Cities: the presets' sizes and the exact segment-versus-prism test."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import box

from mctp.geometry.city.buildings import City
from mctp.geometry.city.presets import real_scale_city, virtual_city


def sampled_clear(city: City, a: np.ndarray, b: np.ndarray, margin: float,
                  step: float = 0.25) -> bool:
    """Independent check: dense points along a->b all keep ``margin`` from every prism."""
    n = max(2, int(np.linalg.norm(b - a) / step) + 2)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    for poly, h in zip(city.footprints, city.heights_m, strict=True):
        low = pts[:, 2] <= h + margin
        if low.any():
            d = shapely.distance(poly, shapely.points(pts[low, :2]))
            if (d < margin - 1e-6).any():
                return False
    return True


def test_virtual_city_matches_paper():
    """67 non-overlapping buildings, 30-60 m footprints, 50-60 m tall, inside 1 km x 1 km."""
    city = virtual_city(seed=7)
    assert len(city) == 67
    assert city.bounds == (0.0, 0.0, 1000.0, 1000.0)
    assert ((city.heights_m >= 50) & (city.heights_m <= 60)).all()
    for poly in city.footprints:
        x0, y0, x1, y1 = poly.bounds
        assert 30 <= x1 - x0 <= 60 and 30 <= y1 - y0 <= 60
        assert x0 >= 0 and y0 >= 0 and x1 <= 1000 and y1 <= 1000
    union = shapely.union_all(city.footprints)
    assert abs(union.area - sum(p.area for p in city.footprints)) < 1e-6


def test_virtual_city_is_seeded():
    """The same seed gives the same city, another seed another."""
    a, b, c = virtual_city(1), virtual_city(1), virtual_city(2)
    assert all(p.equals(q) for p, q in zip(a.footprints, b.footprints, strict=True))
    assert not all(p.equals(q) for p, q in zip(a.footprints, c.footprints, strict=True))


def test_real_scale_city_size():
    """About 12 km2 and 1,500 buildings of varied heights, none overlapping."""
    city = real_scale_city(seed=7)
    assert len(city) == 1500
    assert abs(city.area_km2 - 12.0) < 0.5
    assert np.ptp(city.heights_m) > 100
    union = shapely.union_all(city.footprints)
    assert abs(union.area - sum(p.area for p in city.footprints)) < 1e-3


def test_segments_clear_agrees_with_sampling():
    """The exact clipped-prism test agrees with dense sampling on random segments."""
    city = virtual_city(seed=3)
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(0, 1000, 400), rng.uniform(0, 1000, 400),
                         rng.uniform(0, 80, 400)])
    b = a + rng.normal(0, 80, (400, 3))
    b[:, 2] = np.clip(b[:, 2], 0, 90)
    exact = city.segments_clear(a, b, 5.0)
    sampled = np.array([sampled_clear(city, p, q, 5.0) for p, q in zip(a, b, strict=True)])
    assert exact.sum() > 50 and (~exact).sum() > 50
    # sampling can only miss an intrusion shorter than its step, never invent one
    assert not (exact & ~sampled).any()
    assert (exact == sampled).mean() > 0.99


def test_segment_over_roof_and_vertical():
    """A segment above the inflated roof is clear; one grazing the margin is not."""
    city = City.from_footprints([box(0, 0, 10, 10)], [50.0])
    a = np.array([[-20.0, 5, 56], [-20.0, 5, 54], [-4.0, 5, 0], [-6.0, 5, 0]])
    b = np.array([[30.0, 5, 56], [30.0, 5, 54], [-4.0, 5, 80], [-6.0, 5, 80]])
    assert city.segments_clear(a, b, 5.0).tolist() == [True, False, False, True]


def test_geojson_round_trip(tmp_path):
    """A city survives save and load."""
    city = virtual_city(seed=5)
    loaded = City.load(city.save(tmp_path / "c.geojson"))
    assert loaded.ids == city.ids and loaded.bounds == city.bounds
    assert np.allclose(loaded.heights_m, city.heights_m, atol=1e-3)
    assert all(abs(p.area - q.area) < 0.1 for p, q in zip(loaded.footprints, city.footprints,
                                                            strict=True))
