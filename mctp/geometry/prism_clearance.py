"""Exact segment-versus-inflated-prism tests, compiled with numba.

A building is a prism: a footprint polygon (rings of edges, holes allowed) from the
ground up to its roof. A segment keeps ``margin`` of clearance from it when the part of
the segment below ``roof + margin`` stays at least ``margin`` (horizontally) from the
footprint: its ground projection neither enters the footprint nor comes closer than
``margin`` to any of its edges. This is the footprint buffered by a true circle of
radius ``margin`` (not a polygonal approximation), raised by ``margin``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def polygon_edges(footprints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges (e, 4) as x0 y0 x1 y1 of every ring, offsets (b + 1,) and boxes (b, 4)."""
    edges, offsets, boxes = [], [0], []
    for poly in footprints:
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords)[:, :2]
            edges.append(np.column_stack([xy[:-1], xy[1:]]))
        offsets.append(offsets[-1] + sum(len(r.coords) - 1 for r in (poly.exterior,
                                                                       *poly.interiors)))
        boxes.append(poly.bounds)
    return (np.concatenate(edges).astype(np.float64), np.array(offsets, dtype=np.int64),
            np.array(boxes, dtype=np.float64))


@njit(cache=True, inline="always")
def _point_segment_d2(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = 0.0 if den <= 0.0 else ((px - ax) * dx + (py - ay) * dy) / den
    t = min(1.0, max(0.0, t))
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return ex * ex + ey * ey


@njit(cache=True, inline="always")
def _segments_cross(ax, ay, bx, by, cx, cy, dx, dy):
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    return ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0))


@njit(cache=True)
def _hits(ax, ay, az, bx, by, bz, k, edges, offsets, roofs, margin):
    """Whether segment a->b comes within ``margin`` of building ``k``'s inflated prism."""
    top = roofs[k] + margin
    if az > top and bz > top:
        return False
    dz = bz - az
    t0, t1 = 0.0, 1.0
    if abs(dz) > 1e-12:
        tc = (top - az) / dz
        if az > top:
            t0 = min(1.0, max(0.0, tc))
        if bz > top:
            t1 = min(1.0, max(0.0, tc))
    px, py = ax + t0 * (bx - ax), ay + t0 * (by - ay)
    qx, qy = ax + t1 * (bx - ax), ay + t1 * (by - ay)
    m2 = margin * margin
    inside = False
    for e in range(offsets[k], offsets[k + 1]):
        x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y0 > py) != (y1 > py) and px < x0 + (py - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
        if _segments_cross(px, py, qx, qy, x0, y0, x1, y1):
            return True
        if (_point_segment_d2(px, py, x0, y0, x1, y1) < m2
                or _point_segment_d2(qx, qy, x0, y0, x1, y1) < m2
                or _point_segment_d2(x0, y0, px, py, qx, qy) < m2):
            return True
    return inside


@njit(cache=True)
def pairs_hit(a, b, seg, bld, edges, offsets, roofs, margin):
    """For candidate (segment, building) pairs, whether the segment breaks the margin."""
    out = np.zeros(len(seg), dtype=np.bool_)
    for i in range(len(seg)):
        s, k = seg[i], bld[i]
        out[i] = _hits(a[s, 0], a[s, 1], a[s, 2], b[s, 0], b[s, 1], b[s, 2], k, edges,
                       offsets, roofs, margin)
    return out


@njit(cache=True)
def segments_clear_brute(a, b, boxes, edges, offsets, roofs, margin):
    """Clearance of every segment against every building, with a box prefilter."""
    n = a.shape[0]
    out = np.ones(n, dtype=np.bool_)
    for s in range(n):
        lox, hix = min(a[s, 0], b[s, 0]) - margin, max(a[s, 0], b[s, 0]) + margin
        loy, hiy = min(a[s, 1], b[s, 1]) - margin, max(a[s, 1], b[s, 1]) + margin
        low = min(a[s, 2], b[s, 2])
        for k in range(boxes.shape[0]):
            if (boxes[k, 0] > hix or boxes[k, 2] < lox or boxes[k, 1] > hiy
                    or boxes[k, 3] < loy or low > roofs[k] + margin):
                continue
            if _hits(a[s, 0], a[s, 1], a[s, 2], b[s, 0], b[s, 1], b[s, 2], k, edges, offsets,
                     roofs, margin):
                out[s] = False
                break
    return out
