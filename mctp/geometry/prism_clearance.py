"""Exact segment-versus-inflated-prism tests, compiled with numba.

A building is a prism: a footprint polygon (rings of edges, holes allowed) from the
ground up to its roof. A segment keeps ``margin`` of clearance from it when the part of
the segment below ``roof + margin`` stays at least ``margin`` (horizontally) from the
footprint: its ground projection neither enters the footprint nor comes closer than
``margin`` to any of its edges. This is the footprint buffered by a true circle of
radius ``margin`` (not a polygonal approximation), raised by ``margin``.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
import shapely
from numba import njit

#: The buildings' inflated prisms, as the compiled tests take them (one argument):
#: ``boxes`` (b, 4) the footprints' boxes grown by the margin, ``edges`` (e, 4) and
#: ``offsets`` (b + 1,) the footprints' ring edges (:func:`polygon_edges`), ``roofs``
#: (b,) the roof heights and ``margin`` the clearance the tests ask for.
Prisms = namedtuple("Prisms", ["boxes", "edges", "offsets", "roofs", "margin"])

#: The uniform grid of :class:`PrismIndex` (one argument of the compiled tests):
#: ``grid`` is ``x0, y0, cell, nx, ny``; cell ``c = i * ny + j`` lists the buildings
#: ``cell_items[cell_start[c]:cell_start[c + 1]]``, whose highest raised roof is
#: ``cell_top[c]``.
GridCells = namedtuple("GridCells", ["grid", "cell_start", "cell_items", "cell_top"])


def polygon_edges(footprints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges (e, 4) as x0 y0 x1 y1 of every ring, offsets (b + 1,) and boxes (b, 4).

    Per polygon its exterior ring's edges, then each hole's, in ring order.
    """
    polys = np.asarray(footprints, dtype=object)
    rings, owner = shapely.get_rings(polys, return_index=True)
    xy, ring_of = shapely.get_coordinates(rings, return_index=True)
    same = ring_of[1:] == ring_of[:-1]  # consecutive vertices of one ring: an edge
    edges = np.column_stack([xy[:-1][same], xy[1:][same]]).astype(np.float64)
    per_poly = np.bincount(owner[ring_of[:-1][same]], minlength=len(polys))
    offsets = np.concatenate([[0], np.cumsum(per_poly)]).astype(np.int64)
    return edges, offsets, shapely.bounds(polys).astype(np.float64)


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


@njit(cache=True, inline="always")
def _below_roof_span(az, bz, top):
    """Parameters ``t0 <= t1`` of the part of a->b at or below height ``top``."""
    dz = bz - az
    t0, t1 = 0.0, 1.0
    if abs(dz) > 1e-12:
        tc = (top - az) / dz
        if az > top:
            t0 = min(1.0, max(0.0, tc))
        if bz > top:
            t1 = min(1.0, max(0.0, tc))
    return t0, t1


@njit(cache=True)
def _hits(ax, ay, az, bx, by, bz, k, edges, offsets, roofs, margin):
    """Whether segment a->b comes within ``margin`` of building ``k``'s inflated prism."""
    top = roofs[k] + margin
    if az > top and bz > top:
        return False
    t0, t1 = _below_roof_span(az, bz, top)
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


# ---------------------------------------------------------------- uniform-grid index

#: Side of a cell of :class:`PrismIndex`'s grid (m).
GRID_CELL_M = 40.0


@njit(cache=True, inline="always")
def _crosses_cell(px, py, qx, qy, x0, y0, x1, y1):
    """Whether the segment p->q meets the rectangle [x0, x1] x [y0, y1] (Liang-Barsky)."""
    t0, t1 = 0.0, 1.0
    dx, dy = qx - px, qy - py
    for p, q in ((-dx, px - x0), (dx, x1 - px), (-dy, py - y0), (dy, y1 - py)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                return False
    return True


@njit(cache=True, inline="always")
def _hits_boxed(ax, ay, az, bx, by, bz, k, prisms):
    """:func:`_hits` after a cheap rejection: the part of a->b below the raised roof must
    meet building ``k``'s footprint box grown by the margin (``prisms.boxes``), else it
    keeps the margin (every point within the margin of the footprint lies in that box)."""
    boxes, edges, offsets, roofs, margin = prisms
    top = roofs[k] + margin
    if az > top and bz > top:
        return False
    t0, t1 = _below_roof_span(az, bz, top)
    if not _crosses_cell(ax + t0 * (bx - ax), ay + t0 * (by - ay), ax + t1 * (bx - ax),
                         ay + t1 * (by - ay), boxes[k, 0], boxes[k, 1], boxes[k, 2],
                         boxes[k, 3]):
        return False
    return _hits(ax, ay, az, bx, by, bz, k, edges, offsets, roofs, margin)


@njit(cache=True, inline="always")
def _blocked(a, b, cells, prisms, stamp, tag, use_boxes, near, mark):
    """Whether the segment between the points ``a`` and ``b`` (``x, y, z`` tuples) breaks
    a building's margin, over the buildings of the cells it crosses (only those with
    ``near[k] == mark`` when ``mark >= 0``; each first rejected by its grown box when
    ``use_boxes``). ``stamp[k] == tag`` marks building ``k`` as tested already."""
    ax, ay, az = a
    bx, by, bz = b
    edges, offsets, roofs, margin = prisms.edges, prisms.offsets, prisms.roofs, prisms.margin
    grid, cell_start, cell_items = cells.grid, cells.cell_start, cells.cell_items
    gx, gy, cell = grid[0], grid[1], grid[2]
    nx, ny = int(grid[3]), int(grid[4])
    i0 = max(int((min(ax, bx) - gx) // cell), 0)
    i1 = min(int((max(ax, bx) - gx) // cell), nx - 1)
    j0 = max(int((min(ay, by) - gy) // cell), 0)
    j1 = min(int((max(ay, by) - gy) // cell), ny - 1)
    eps = 1e-9 * cell
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            if cell_start[c] == cell_start[c + 1]:
                continue
            if (i1 > i0 or j1 > j0) and not _crosses_cell(
                    ax, ay, bx, by, gx + i * cell - eps, gy + j * cell - eps,
                    gx + (i + 1) * cell + eps, gy + (j + 1) * cell + eps):
                continue
            for q in range(cell_start[c], cell_start[c + 1]):
                k = cell_items[q]
                if stamp[k] == tag or (mark >= 0 and near[k] != mark):
                    continue
                stamp[k] = tag
                if use_boxes:
                    if _hits_boxed(ax, ay, az, bx, by, bz, k, prisms):
                        return True
                elif _hits(ax, ay, az, bx, by, bz, k, edges, offsets, roofs, margin):
                    return True
    return False


@njit(cache=True)
def segment_blocked(a, b, cells, prisms, stamp, tag):
    """Whether the segment between the points ``a`` and ``b`` (``x, y, z`` tuples) breaks
    the margin of a building listed in the cells it crosses.

    ``cells`` and ``prisms`` are a :class:`PrismIndex`'s (:attr:`PrismIndex.grid_args`);
    ``stamp[k] == tag`` marks building ``k`` as tested for this segment already.
    """
    return _blocked(a, b, cells, prisms, stamp, tag, False, stamp, -1)


@njit(cache=True)
def segment_blocked_boxed(a, b, cells, prisms, stamp, tag):
    """:func:`segment_blocked` with each building first rejected by its grown box
    (``prisms.boxes``): the same answer, fewer exact tests."""
    return _blocked(a, b, cells, prisms, stamp, tag, True, stamp, -1)


@njit(cache=True, nogil=True)
def grid_segments_clear(a, b, cells, prisms):
    """Clearance of every segment ``a[s] -> b[s]`` through the grid index."""
    n = a.shape[0]
    out = np.ones(n, dtype=np.bool_)
    stamp = np.full(prisms.roofs.shape[0], -1, dtype=np.int64)
    for s in range(n):
        if segment_blocked_boxed((a[s, 0], a[s, 1], a[s, 2]), (b[s, 0], b[s, 1], b[s, 2]),
                                 cells, prisms, stamp, s):
            out[s] = False
    return out


@njit(cache=True, inline="always")
def _cell_index(v, origin, cell, inv):
    """``int((v - origin) // cell)``, by a multiplication where that is exact (the
    quotient farther than 1e-9 from a whole number), else by the floor division."""
    t = (v - origin) * inv
    f = np.floor(t)
    if t - f < 1e-9 or f + 1.0 - t < 1e-9:
        return int((v - origin) // cell)
    return int(f)


@njit(cache=True, nogil=True)
def grid_pairs_clear(xyz, first, second, lo, hi, out, cells, prisms):
    """``out[s]``, ``lo <= s < hi``: whether segment ``xyz[first[s]] -> xyz[second[s]]``
    keeps the margin; the answer of :func:`grid_segments_clear`, with less work.

    The same buildings are tested: those of the cells of the segment's box that it
    crosses (:func:`_crosses_cell`, the same test), but the cells are looked at column
    by column only over the rows of cells the segment spans in that column (widened by
    1e-6 of a cell, so no crossed cell is missed); and a cell whose highest raised roof
    (``cell_top``) is below both ends is passed over (each of its buildings would be
    cleared by :func:`_hits`'s first test). The building that blocked the previous
    segment is tested first (consecutive segments mostly share an end, and often their
    blocker): a segment is blocked when any building breaks its margin, so which is tested
    first does not change the answer.
    """
    grid, cell_start, cell_items, cell_top = cells
    boxes, roofs, margin = prisms.boxes, prisms.roofs, prisms.margin
    gx, gy, cell = grid[0], grid[1], grid[2]
    nx, ny = int(grid[3]), int(grid[4])
    inv = 1.0 / cell
    eps = 1e-9 * cell
    widen = 1e-6 * cell
    stamp = np.full(roofs.shape[0], -1, dtype=np.int64)
    last = -1  # the building that blocked the previous segment
    for s in range(lo, hi):
        u, w = first[s], second[s]
        ax, ay, az = xyz[u, 0], xyz[u, 1], xyz[u, 2]
        bx, by, bz = xyz[w, 0], xyz[w, 1], xyz[w, 2]
        low = min(az, bz)
        lox, hix, loy, hiy = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
        if last >= 0:
            stamp[last] = s
            if (not (boxes[last, 0] > hix or boxes[last, 2] < lox or boxes[last, 1] > hiy
                     or boxes[last, 3] < loy or low > roofs[last] + margin)
                    and _hits_boxed(ax, ay, az, bx, by, bz, last, prisms)):
                out[s] = False
                continue
        i0 = max(_cell_index(lox, gx, cell, inv), 0)
        i1 = min(_cell_index(hix, gx, cell, inv), nx - 1)
        j0 = max(_cell_index(loy, gy, cell, inv), 0)
        j1 = min(_cell_index(hiy, gy, cell, inv), ny - 1)
        several = i1 > i0 or j1 > j0
        dx = bx - ax
        steep = abs(dx) <= widen
        slope = 0.0 if steep else (by - ay) / dx
        blocked = False
        for i in range(i0, i1 + 1):
            jlo, jhi = j0, j1
            if several and not steep:
                xa = max(lox, gx + i * cell - eps)
                xb = min(hix, gx + (i + 1) * cell + eps)
                ya = ay + (xa - ax) * slope
                yb = ay + (xb - ax) * slope
                jlo = max(j0, int(np.floor((min(ya, yb) - widen - gy) * inv)))
                jhi = min(j1, int(np.floor((max(ya, yb) + widen - gy) * inv)))
            for j in range(jlo, jhi + 1):
                c = i * ny + j
                if cell_start[c] == cell_start[c + 1] or low > cell_top[c]:
                    continue
                if several and not _crosses_cell(
                        ax, ay, bx, by, gx + i * cell - eps, gy + j * cell - eps,
                        gx + (i + 1) * cell + eps, gy + (j + 1) * cell + eps):
                    continue
                for q in range(cell_start[c], cell_start[c + 1]):
                    k = cell_items[q]
                    if (boxes[k, 0] > hix or boxes[k, 2] < lox or boxes[k, 1] > hiy
                            or boxes[k, 3] < loy or low > roofs[k] + margin):
                        continue
                    if stamp[k] == s:
                        continue
                    stamp[k] = s
                    if _hits_boxed(ax, ay, az, bx, by, bz, k, prisms):
                        blocked = True
                        last = k
                        break
                if blocked:
                    break
            if blocked:
                break
        out[s] = not blocked


@njit(cache=True)
def grid_ranges_clear(xyz, first, last, cells, prisms):
    """For each range ``r``, whether the polyline ``xyz[first[r]:last[r] + 1]`` is clear.

    Each range first marks the buildings that can break its margin at all: those in the
    cells under its box whose grown box meets its box (grown by 1 nm) and whose raised
    roof is not below its lowest point (no segment of the range comes near any other:
    every segment lies in that box). A range near none is clear; the others' segments
    are tested as :func:`segment_blocked_boxed` does, against the marked buildings only.
    """
    grid, cell_start, cell_items = cells.grid, cells.cell_start, cells.cell_items
    boxes, roofs, margin = prisms.boxes, prisms.roofs, prisms.margin
    out = np.ones(first.shape[0], dtype=np.bool_)
    stamp = np.full(roofs.shape[0], -1, dtype=np.int64)
    near = np.full(roofs.shape[0], -1, dtype=np.int64)  # near[k] == r: k may block r
    gx, gy, cell = grid[0], grid[1], grid[2]
    nx, ny = int(grid[3]), int(grid[4])
    tag = 0
    for r in range(first.shape[0]):
        lo, hi = first[r], last[r]
        x0, y0, z0 = xyz[lo, 0], xyz[lo, 1], xyz[lo, 2]
        x1, y1 = x0, y0
        for v in range(lo + 1, hi + 1):
            x0, x1 = min(x0, xyz[v, 0]), max(x1, xyz[v, 0])
            y0, y1 = min(y0, xyz[v, 1]), max(y1, xyz[v, 1])
            z0 = min(z0, xyz[v, 2])
        x0, y0, x1, y1 = x0 - 1e-9, y0 - 1e-9, x1 + 1e-9, y1 + 1e-9
        marked = False
        for i in range(max(int((x0 - gx) // cell), 0), min(int((x1 - gx) // cell), nx - 1) + 1):
            for j in range(max(int((y0 - gy) // cell), 0),
                           min(int((y1 - gy) // cell), ny - 1) + 1):
                c = i * ny + j
                for q in range(cell_start[c], cell_start[c + 1]):
                    k = cell_items[q]
                    if (near[k] != r and boxes[k, 0] <= x1 and boxes[k, 2] >= x0
                            and boxes[k, 1] <= y1 and boxes[k, 3] >= y0
                            and not z0 > roofs[k] + margin):
                        near[k] = r
                        marked = True
        if not marked:
            continue
        for s in range(lo, hi):
            tag += 1
            if _blocked((xyz[s, 0], xyz[s, 1], xyz[s, 2]),
                        (xyz[s + 1, 0], xyz[s + 1, 1], xyz[s + 1, 2]), cells, prisms, stamp,
                        tag, True, near, r):
                out[r] = False
                break
    return out


class PrismIndex:
    """The buildings' inflated prisms in a uniform grid, for fast batched clearance tests.

    Each cell of side :data:`GRID_CELL_M` lists the buildings whose footprint box, grown
    by the margin, overlaps it; a segment is tested exactly (as :func:`pairs_hit`) against
    the buildings of the cells its ground projection crosses. An instance is a
    :data:`mctp.geometry.flight.smoothing.ClearanceTest` (``index(points)``: is the polyline
    clear) and tests many polylines in one compiled call (:meth:`ranges_clear`).

    Parameters
    ----------
    footprints
        Building footprints (shapely polygons).
    heights_m
        Roof heights.
    margin_m
        Clearance the tests ask for.
    cell_m
        Grid cell side (m).

    Attributes
    ----------
    cells, prisms
        The index as the compiled tests take it (:class:`GridCells`, :class:`Prisms`).
    """

    def __init__(self, footprints, heights_m, margin_m: float, cell_m: float = GRID_CELL_M):
        self.edges, self.offsets, boxes = polygon_edges(footprints)
        self.roofs = np.ascontiguousarray(heights_m, dtype=np.float64)
        self.margin_m = float(margin_m)
        grown = boxes + np.array([-1.0, -1.0, 1.0, 1.0]) * (self.margin_m + 1e-6)
        self.boxes = np.ascontiguousarray(grown)
        x0, y0 = grown[:, 0].min(), grown[:, 1].min()
        nx = int((grown[:, 2].max() - x0) // cell_m) + 1
        ny = int((grown[:, 3].max() - y0) // cell_m) + 1
        i0 = ((grown[:, 0] - x0) // cell_m).astype(np.int64)
        i1 = ((grown[:, 2] - x0) // cell_m).astype(np.int64)
        j0 = ((grown[:, 1] - y0) // cell_m).astype(np.int64)
        j1 = ((grown[:, 3] - y0) // cell_m).astype(np.int64)
        # every cell (i, j) of each building's box, building by building, i then j
        wide, tall = i1 - i0 + 1, j1 - j0 + 1
        items = np.repeat(np.arange(len(boxes), dtype=np.int64), wide * tall)
        rank = np.arange(len(items)) - np.repeat(np.cumsum(wide * tall) - wide * tall,
                                                 wide * tall)
        cells = ((i0[items] + rank // tall[items]) * ny + j0[items] + rank % tall[items])
        order = np.argsort(cells, kind="stable")
        self.cell_items = np.ascontiguousarray(items[order])
        self.cell_start = np.searchsorted(cells[order], np.arange(nx * ny + 1)).astype(np.int64)
        self.grid = np.array([x0, y0, float(cell_m), float(nx), float(ny)])
        top = np.full(nx * ny, -np.inf)  # per cell its buildings' highest raised roof
        np.maximum.at(top, cells, self.roofs[items] + self.margin_m)
        self.cell_top = top
        self.cells = GridCells(self.grid, self.cell_start, self.cell_items, self.cell_top)
        self.prisms = Prisms(self.boxes, self.edges, self.offsets, self.roofs, self.margin_m)

    @property
    def grid_args(self) -> tuple[GridCells, Prisms]:
        """The index as the trailing arguments of :func:`grid_ranges_clear`,
        :func:`grid_segments_clear` and :func:`grid_pairs_clear` (for compiled callers)."""
        return self.cells, self.prisms

    def segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """True for each segment ``a[s] -> b[s]`` that keeps the margin."""
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 3))
        b = np.ascontiguousarray(np.asarray(b, dtype=np.float64).reshape(-1, 3))
        return grid_segments_clear(a, b, *self.grid_args)

    def pairs_clear(self, xyz: np.ndarray, first: np.ndarray, second: np.ndarray,
                    out: np.ndarray | None = None, lo: int = 0, hi: int | None = None
                    ) -> np.ndarray:
        """Whether each segment ``xyz[first[s]] -> xyz[second[s]]`` keeps the margin.

        The answers of :meth:`segments_clear` on the gathered ends, without gathering
        them (:func:`grid_pairs_clear`); with ``out``, only ``out[lo:hi]`` is written (a
        thread each over disjoint ranges, the kernel holds no GIL).
        """
        if out is None:
            out = np.empty(len(first), dtype=bool)
        hi = len(first) if hi is None else hi
        grid_pairs_clear(xyz, first, second, lo, hi, out, *self.grid_args)
        return out

    def ranges_clear(self, xyz: np.ndarray, first: np.ndarray, last: np.ndarray) -> np.ndarray:
        """For each ``r``, whether the polyline ``xyz[first[r]:last[r] + 1]`` keeps the margin."""
        return grid_ranges_clear(np.ascontiguousarray(xyz, dtype=np.float64),
                                 np.ascontiguousarray(first, dtype=np.int64),
                                 np.ascontiguousarray(last, dtype=np.int64), *self.grid_args)

    def __call__(self, points: np.ndarray) -> bool:
        """Whether the polyline through ``points`` (m, 3), m >= 2, keeps the margin."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return bool(self.ranges_clear(points, np.array([0]), np.array([len(points) - 1]))[0])
