"""The 4D intersection test of F3548 volumes against a brute-force double loop."""

from __future__ import annotations

import numpy as np
import shapely

from mctp.export.f3548 import intersecting_pairs


def test_intersecting_pairs_match_brute_force():
    """Random discs and corridors with time and altitude ranges: the STRtree + filter
    answer is exactly the pairs a double loop finds (different drones, positive overlap
    in time and altitude, outlines that intersect)."""
    rng = np.random.default_rng(4)
    n = 300
    uav = rng.integers(0, 12, n)
    centres = rng.uniform(0, 400, (n, 2))
    ends = centres + rng.normal(0, 40, (n, 2))
    outline = np.empty(n, dtype=object)
    outline[:] = [shapely.LineString([c, e]).buffer(9.5) if k % 2 else
                  shapely.Point(c).buffer(9.5) for k, (c, e) in enumerate(zip(centres, ends,
                                                                                strict=True))]
    t0 = rng.uniform(0, 100, n)
    t1 = t0 + rng.uniform(0.1, 20, n)
    t1[::17] = t0[::17]  # some zero-length windows
    z0 = rng.uniform(20, 60, n)
    z1 = z0 + rng.uniform(0.5, 10, n)
    got = {tuple(p) for p in intersecting_pairs(uav, t0, t1, outline, z0, z1)}
    brute = set()
    for i in range(n):
        for j in range(i + 1, n):
            if (uav[i] != uav[j] and t0[i] < t1[j] and t0[j] < t1[i] and z0[i] < z1[j]
                    and z0[j] < z1[i] and outline[i].intersects(outline[j])):
                brute.add((i, j))
    assert got == brute and len(brute) > 5
    some = np.arange(0, n, 7)
    part = {tuple(p) for p in intersecting_pairs(uav, t0, t1, outline, z0, z1, query=some)}
    assert part == {p for p in brute if p[0] in set(some) or p[1] in set(some)}
