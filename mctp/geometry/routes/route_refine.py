"""Compiled kernels of route refinement: relevelling, skipping and sliding vertices.

The Python reference of the relevelling is :func:`mctp.geometry.routes.routing.relevelled`;
these kernels do the same with the exact prism clearance test of
:mod:`mctp.geometry.prism_clearance` (through its grid index), so that a route can be tried in many
variants at little cost.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from mctp.geometry.prism_clearance import segment_blocked

#: The speed limits of a polyline's time (m/s): horizontal, climbing and descending.
Speeds = namedtuple("Speeds", ["v_h", "v_up", "v_down"])


@njit(cache=True)
def walk_back(pred, source, target):
    """Nodes of the path from ``source`` to ``target`` along a search's predecessors."""
    count = 1
    v = target
    while v != source:
        v = pred[v]
        count += 1
    out = np.empty(count, dtype=np.int64)
    v = target
    for i in range(count - 1, -1, -1):
        out[i] = v
        if i:
            v = pred[v]
    return out


@njit(cache=True)
def walk_forward(succ, source, target):
    """Nodes of the path from ``source`` to ``target`` along a backward search's
    successors (:func:`walk_back` from ``target`` to ``source``, reversed)."""
    return walk_back(succ, target, source)[::-1].copy()


@njit(cache=True)
def edges_meeting(edges, boxes, x0, y0, x1, y1):
    """The rows of ``edges`` (in order) whose ``boxes`` (``min x, min y, max x, max y``)
    meet the box ``x0 .. x1, y0 .. y1`` (touching counts, as an STRtree query)."""
    keep = np.empty(boxes.shape[0], dtype=np.int64)
    count = 0
    for e in range(boxes.shape[0]):
        if boxes[e, 0] <= x1 and boxes[e, 2] >= x0 and boxes[e, 1] <= y1 and boxes[e, 3] >= y0:
            keep[count] = e
            count += 1
    out = np.empty((count, edges.shape[1]))
    for r in range(count):
        out[r] = edges[keep[r]]
    return out


@njit(cache=True)
def _first_blocked(xyz, lo, hi, cells, prisms, stamp, tags):
    """Index of the first segment ``k`` in ``lo .. hi - 1`` that breaks the margin, or -1,
    with the caller's marks: ``stamp[b] == tag`` says building
    ``b`` is tested for the segment of that tag already; each segment takes the next
    tag of the counter ``tags[0]`` (one mark array serves every test of a refinement)."""
    for k in range(lo, hi):
        tags[0] += 1
        if segment_blocked((xyz[k, 0], xyz[k, 1], xyz[k, 2]),
                           (xyz[k + 1, 0], xyz[k + 1, 1], xyz[k + 1, 2]), cells, prisms, stamp,
                           tags[0]):
            return k
    return -1


@njit(cache=True)
def relevel(original, cells, prisms):
    """Altitudes spread evenly along the ground track, pinned where that is blocked.

    Same rule as :func:`mctp.geometry.routes.routing.relevelled`; ``cells`` and
    ``prisms`` are a :class:`~mctp.geometry.prism_clearance.PrismIndex`'s.
    """
    return _relevel(original, cells, prisms, np.full(prisms.roofs.shape[0], -1, dtype=np.int64),
                    np.zeros(1, dtype=np.int64))


@njit(cache=True)
def _relevel(original, cells, prisms, stamp, tags):
    """:func:`relevel` with the caller's marks (:func:`_first_blocked`)."""
    m = original.shape[0]
    xyz = original.copy()
    ground = np.zeros(m)
    for i in range(1, m):
        ground[i] = ground[i - 1] + np.hypot(original[i, 0] - original[i - 1, 0],
                                             original[i, 1] - original[i - 1, 1])
    stack_lo = np.empty(2 * m + 2, dtype=np.int64)
    stack_hi = np.empty(2 * m + 2, dtype=np.int64)
    top = 0
    stack_lo[0], stack_hi[0] = 0, m - 1
    top = 1
    while top > 0:
        top -= 1
        lo, hi = stack_lo[top], stack_hi[top]
        span = ground[hi] - ground[lo]
        if hi - lo < 2 or span <= 0:
            continue
        for v in range(lo + 1, hi):
            xyz[v, 2] = xyz[lo, 2] + (xyz[hi, 2] - xyz[lo, 2]) * (ground[v] - ground[lo]) / span
        bad = _first_blocked(xyz, lo, hi, cells, prisms, stamp, tags)
        if bad < 0:
            continue
        pin = -1
        moved = -1.0
        for v in (bad, bad + 1):
            if lo < v < hi and abs(xyz[v, 2] - original[v, 2]) > moved:
                pin, moved = v, abs(xyz[v, 2] - original[v, 2])
        for v in range(lo + 1, hi):
            xyz[v, 2] = original[v, 2]
        stack_lo[top], stack_hi[top] = lo, pin
        stack_lo[top + 1], stack_hi[top + 1] = pin, hi
        top += 2
    return xyz


@njit(cache=True)
def polyline_time(xyz, v_h, v_up, v_down):
    """Speed-limit time of a polyline: sum of ``max(dxy / v_h, climb or descent time)``."""
    total = 0.0
    for i in range(xyz.shape[0] - 1):
        dxy = np.hypot(xyz[i + 1, 0] - xyz[i, 0], xyz[i + 1, 1] - xyz[i, 1])
        dz = xyz[i + 1, 2] - xyz[i, 2]
        vertical = dz / v_up if dz > 0 else -dz / v_down
        total += max(dxy / v_h, vertical)
    return total


@njit(cache=True)
def shortest_via(ax, ay, bx, by, x0, y0, x1, y1):
    """The point of segment ``(x0, y0)-(x1, y1)`` minimising ``|x - a| + |x - b|``."""
    ux, uy = x1 - x0, y1 - y0
    length = np.hypot(ux, uy)
    if length <= 0:
        return x0, y0
    ux, uy = ux / length, uy / length
    nx, ny = -uy, ux
    ta = (ax - x0) * ux + (ay - y0) * uy
    tb = (bx - x0) * ux + (by - y0) * uy
    sa = abs((ax - x0) * nx + (ay - y0) * ny)
    sb = abs((bx - x0) * nx + (by - y0) * ny)
    den = sa + sb
    t = ta if den <= 1e-12 else ta + (tb - ta) * sa / den
    t = min(max(t, 0.0), length)
    return x0 + t * ux, y0 + t * uy


@njit(cache=True)
def _accept(candidate, best_t, cells, prisms, speeds, stamp, tags):
    """The relevelled candidate and its time if clear and faster (else an empty array)."""
    level = _relevel(candidate, cells, prisms, stamp, tags)
    t = polyline_time(level, speeds.v_h, speeds.v_up, speeds.v_down)
    if t < best_t - 1e-9 and _first_blocked(level, 0, level.shape[0] - 1, cells, prisms,
                                            stamp, tags) < 0:
        return level, t
    return np.empty((0, 3)), best_t


@njit(cache=True)
def _pair_time(za, z, zb, g1, g2, v_h, v_up, v_down):
    """Time of the two segments ``a -> v -> b`` with ``v`` at height ``z``."""
    d1, d2 = z - za, zb - z
    t1 = d1 / v_up if d1 > 0 else -d1 / v_down
    t2 = d2 / v_up if d2 > 0 else -d2 / v_down
    return max(g1 / v_h, t1) + max(g2 / v_h, t2)


@njit(cache=True)
def polish_altitudes(xyz, cells, prisms, speeds):
    """Move each inner vertex up or down towards its best height while the route is clear.

    With its neighbours fixed, a vertex's two segments take a convex piecewise-linear
    time in its height, least at one of six break points; the vertex moves towards the
    nearest least one, as far as its two segments stay clear (bisection). Returns
    whether some vertex moved.
    """
    return _polish_altitudes(xyz, cells, prisms, speeds,
                             np.full(prisms.roofs.shape[0], -1, dtype=np.int64),
                             np.zeros(1, dtype=np.int64))


@njit(cache=True)
def _polish_altitudes(xyz, cells, prisms, speeds, stamp, tags):
    """:func:`polish_altitudes` with the caller's marks (:func:`_first_blocked`)."""
    v_h, v_up, v_down = speeds
    moved_any = False
    cand = np.empty(6)
    seg = np.empty((3, 3))
    for i in range(1, xyz.shape[0] - 1):
        za, z0, zb = xyz[i - 1, 2], xyz[i, 2], xyz[i + 1, 2]
        g1 = np.hypot(xyz[i, 0] - xyz[i - 1, 0], xyz[i, 1] - xyz[i - 1, 1])
        g2 = np.hypot(xyz[i + 1, 0] - xyz[i, 0], xyz[i + 1, 1] - xyz[i, 1])
        cand[0], cand[1] = za + g1 * v_up / v_h, za - g1 * v_down / v_h
        cand[2], cand[3] = zb - g2 * v_up / v_h, zb + g2 * v_down / v_h
        cand[4], cand[5] = za, zb
        t0 = _pair_time(za, z0, zb, g1, g2, v_h, v_up, v_down)
        best_t, target = t0, z0
        for c in cand:
            t = _pair_time(za, c, zb, g1, g2, v_h, v_up, v_down)
            if t < best_t - 1e-9 or (abs(t - best_t) <= 1e-9 and abs(c - z0) < abs(target - z0)):
                best_t, target = t, c
        if best_t >= t0 - 1e-9:
            continue
        seg[0], seg[1], seg[2] = xyz[i - 1], xyz[i], xyz[i + 1]
        seg[1, 2] = target
        if _first_blocked(seg, 0, 2, cells, prisms, stamp, tags) < 0:
            reach = target
        else:
            lo, hi = z0, target  # lo clear, hi blocked
            for _ in range(14):
                mid = 0.5 * (lo + hi)
                seg[1, 2] = mid
                if _first_blocked(seg, 0, 2, cells, prisms, stamp, tags) < 0:
                    lo = mid
                else:
                    hi = mid
            reach = lo
        if _pair_time(za, reach, zb, g1, g2, v_h, v_up, v_down) < t0 - 1e-9:
            xyz[i, 2] = reach
            moved_any = True
    return moved_any


@njit(cache=True)
def refine(xyz, outline, cells, prisms, speeds, rounds, on_edge):
    """Skip and slide inner vertices while the speed-limit time drops (see RouteRefiner).

    Parameters
    ----------
    xyz
        ``(m, 3)`` clear route polyline.
    outline
        ``(e, 4)`` outline edges along which vertices may slide.
    cells, prisms
        The city's prisms in their grid, as for
        :func:`mctp.geometry.prism_clearance.grid_segments_clear`.
    speeds
        Speed limits (:data:`Speeds`).
    rounds
        Passes at most.
    on_edge
        Distance under which a vertex lies on an outline edge.
    """
    best = xyz.copy()
    v_h, v_up, v_down = speeds
    best_t = polyline_time(best, v_h, v_up, v_down)
    stamp = np.full(prisms.roofs.shape[0], -1, dtype=np.int64)
    tags = np.zeros(1, dtype=np.int64)
    shares = np.array([1.0, 0.5, 0.25])
    for _ in range(rounds):
        changed = False
        i = 1
        while i < best.shape[0] - 1:
            cand = np.concatenate((best[:i], best[i + 1:]))
            level, t = _accept(cand, best_t, cells, prisms, speeds, stamp, tags)
            if level.shape[0] > 0:
                best, best_t, changed = level, t, True
                continue
            i += 1
        for i in range(1, best.shape[0] - 1):
            vx, vy = best[i, 0], best[i, 1]
            for e in range(outline.shape[0]):
                x0, y0, x1, y1 = outline[e, 0], outline[e, 1], outline[e, 2], outline[e, 3]
                if (vx < min(x0, x1) - on_edge or vx > max(x0, x1) + on_edge
                        or vy < min(y0, y1) - on_edge or vy > max(y0, y1) + on_edge):
                    continue
                ex, ey = x1 - x0, y1 - y0
                den = ex * ex + ey * ey
                s = 0.0 if den <= 0 else ((vx - x0) * ex + (vy - y0) * ey) / den
                s = min(1.0, max(0.0, s))
                if np.hypot(x0 + s * ex - vx, y0 + s * ey - vy) > on_edge:
                    continue
                tx, ty = shortest_via(best[i - 1, 0], best[i - 1, 1], best[i + 1, 0],
                                      best[i + 1, 1], x0, y0, x1, y1)
                if np.hypot(tx - vx, ty - vy) <= 1e-3:
                    continue
                for share in shares:
                    moved = best.copy()
                    moved[i, 0] = vx + share * (tx - vx)
                    moved[i, 1] = vy + share * (ty - vy)
                    level, t = _accept(moved, best_t, cells, prisms, speeds, stamp, tags)
                    if level.shape[0] > 0:
                        best, best_t, changed = level, t, True
                        break
                vx, vy = best[i, 0], best[i, 1]
        if _polish_altitudes(best, cells, prisms, speeds, stamp, tags):
            best_t = polyline_time(best, v_h, v_up, v_down)
            changed = True
        if not changed:
            break
    return best, best_t
