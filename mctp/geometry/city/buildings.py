"""The city: building footprints with heights, in a local metric frame; GeoJSON io.

Buildings are vertical prisms (a footprint polygon from the ground to ``height_m``).
Collision tests inflate every prism by a safety margin: the footprint is buffered by the
margin (a true distance, round corners) and the roof raised by it.

The city file is a GeoJSON FeatureCollection in metres (x east, y north), one Polygon per
building with properties ``height_m`` (required) and ``id`` (optional), an optional
``bbox`` giving the city's bounds, and, for a georeferenced city, the ``crs`` and
``origin`` members of :class:`mctp.geometry.city.georeference.Georef` (where the local frame sits
on the globe).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, mapping, shape

from mctp.errors import InputError
from mctp.geometry.city.georeference import Georef
from mctp.support.input_files import load_json

#: How far the bounds reach past the buildings when a city file gives no ``bbox``.
DEFAULT_BOUNDS_PAD_M = 100.0


@dataclass(frozen=True)
class City:
    """Buildings as prisms: ``footprints[k]`` from the ground up to ``heights_m[k]``.

    Parameters
    ----------
    footprints
        One valid shapely Polygon per building, in metres.
    heights_m
        Roof heights, positive and finite.
    ids
        Building ids, unique.
    bounds
        ``(xmin, ymin, xmax, ymax)`` of the city area.
    name
        A label for messages.
    georef
        Where the local frame sits on the globe, or ``None`` for an unreferenced city
        (presets, metric GeoJSON, meshes).
    """

    footprints: tuple[Polygon, ...]
    heights_m: np.ndarray
    ids: tuple[str, ...]
    bounds: tuple[float, float, float, float]
    name: str = "city"
    georef: Georef | None = None

    def __post_init__(self) -> None:
        heights = np.array(self.heights_m, dtype=float)
        heights.setflags(write=False)
        object.__setattr__(self, "heights_m", heights)
        object.__setattr__(self, "footprints", tuple(self.footprints))
        object.__setattr__(self, "ids", tuple(str(i) for i in self.ids))
        object.__setattr__(self, "bounds", tuple(float(b) for b in self.bounds))
        n = len(self.footprints)
        if n == 0:
            raise InputError(f"{self.name}: the city has no buildings")
        if len(heights) != n or len(self.ids) != n:
            raise InputError(f"{self.name}: footprints, heights and ids differ in length")
        if len(set(self.ids)) != n:
            raise InputError(f"{self.name}: building ids are not unique")
        for k, (poly, h) in enumerate(zip(self.footprints, heights, strict=True)):
            where = f"{self.name}: building {k} (id '{self.ids[k]}')"
            if not math.isfinite(h) or h <= 0:
                raise InputError(f"{where}: height_m must be a finite number > 0, got {h}")
            if not isinstance(poly, Polygon) or poly.is_empty or not poly.is_valid:
                raise InputError(f"{where}: footprint must be a valid, non-empty polygon")
        x0, y0, x1, y1 = self.bounds
        if not (x1 > x0 and y1 > y0) or not all(map(math.isfinite, self.bounds)):
            raise InputError(f"{self.name}: bounds must be [xmin, ymin, xmax, ymax], got "
                             f"{list(self.bounds)}")

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_footprints(cls, footprints, heights_m, ids=None, bounds=None,
                        name: str = "city", georef: Georef | None = None) -> City:
        """Build a city, defaulting ids to ``b1..bn`` and bounds to the footprints padded."""
        footprints = tuple(footprints)
        if ids is None:
            ids = [f"b{k + 1}" for k in range(len(footprints))]
        if bounds is None:
            if not footprints:
                raise InputError(f"{name}: the city has no buildings")
            x0, y0, x1, y1 = shapely.total_bounds(np.array(footprints, dtype=object))
            pad = DEFAULT_BOUNDS_PAD_M
            bounds = (x0 - pad, y0 - pad, x1 + pad, y1 + pad)
        return cls(footprints, np.asarray(heights_m, dtype=float), tuple(ids), bounds, name,
                   georef)

    # ------------------------------------------------------------------ properties

    def __len__(self) -> int:
        return len(self.footprints)

    @property
    def area_km2(self) -> float:
        """Area of the city's bounds in square kilometres."""
        x0, y0, x1, y1 = self.bounds
        return (x1 - x0) * (y1 - y0) / 1e6

    @cached_property
    def _footprint_array(self) -> np.ndarray:
        return np.array(self.footprints, dtype=object)

    def inflated(self, margin_m: float) -> tuple[np.ndarray, np.ndarray, shapely.STRtree]:
        """Footprints buffered by ``margin_m``, raised roofs, and an STRtree over them."""
        cache = self.__dict__.setdefault("_inflated_cache", {})
        key = round(float(margin_m), 9)
        if key not in cache:
            polys = _inflate(self._footprint_array, margin_m)
            shapely.prepare(polys)
            cache[key] = (polys, self.heights_m + margin_m, shapely.STRtree(polys))
        return cache[key]

    # ------------------------------------------------------------------ collision tests

    def building_at(self, xyz, margin_m: float = 0.0) -> str | None:
        """Id of the (inflated) building that contains point ``xyz``, or ``None``."""
        polys, roofs, tree = self.inflated(margin_m)
        point = shapely.points(xyz[0], xyz[1])
        for j in tree.query(point, predicate="intersects"):
            if xyz[2] <= roofs[j]:
                return self.ids[j]
        return None

    def points_clear(self, xyz: np.ndarray, margin_m: float) -> np.ndarray:
        """True for each point (n, 3) at least ``margin_m`` from every building."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        _, roofs, tree = self.inflated(margin_m)
        return _clear_of(xyz, shapely.points(xyz[:, :2]), tree, roofs)

    def points_clear_nearby(self, xyz: np.ndarray, margin_m: float) -> np.ndarray:
        """:meth:`points_clear`'s answers, with only the footprints near the points
        inflated (not cached): for a few points, without inflating the whole city.

        A footprint's inflated polygon lies within ``margin_m`` of it (the buffer's arcs
        are chords of the true circle), so a footprint farther than that (plus a hair)
        from every point holds none of them; the others are inflated, prepared and
        queried as in :meth:`inflated`.
        """
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        raw, _, tree = self.inflated(0.0)
        points = shapely.points(xyz[:, :2])
        near = np.unique(tree.query(points, predicate="dwithin",
                                    distance=margin_m * (1 + 1e-9) + 1e-9)[1])
        polys = _inflate(raw[near], margin_m)
        shapely.prepare(polys)
        return _clear_of(xyz, points, shapely.STRtree(polys), self.heights_m[near] + margin_m)

    def segments_clear(self, a: np.ndarray, b: np.ndarray, margin_m: float) -> np.ndarray:
        """True for each straight segment ``a[k] -> b[k]`` that keeps ``margin_m`` clearance.

        Exact for prisms (:mod:`mctp.geometry.prism_clearance`): each segment is clipped
        to the part below the raised roof, whose ground projection must stay ``margin_m``
        from the footprint. The candidate buildings come from a uniform grid over the
        inflated footprints (:meth:`prism_index`), in one compiled call.
        """
        return self.prism_index(margin_m).segments_clear(a, b)

    def prism_index(self, margin_m: float):
        """The :class:`~mctp.geometry.prism_clearance.PrismIndex` of the buildings with
        ``margin_m`` (built once per margin): batched exact clearance tests."""
        from mctp.geometry.prism_clearance import PrismIndex

        cache = self.__dict__.setdefault("_prism_index_cache", {})
        key = round(float(margin_m), 9)
        if key not in cache:
            cache[key] = PrismIndex(self.footprints, self.heights_m, margin_m)
        return cache[key]

    def polyline_clear(self, xyz: np.ndarray, margin_m: float) -> bool:
        """True when the polyline through the points ``xyz`` (n, 3) keeps the clearance."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        if len(xyz) < 2:
            return bool(self.points_clear(xyz, margin_m).all())
        return self.prism_index(margin_m)(xyz)

    # ------------------------------------------------------------------ GeoJSON io

    def to_geojson(self) -> dict:
        """The city as a GeoJSON FeatureCollection dict (local metres)."""
        features = [
            {"type": "Feature",
             "properties": {"id": i, "height_m": round(float(h), 3)},
             "geometry": mapping(shapely.set_precision(p, 0.001))}
            for p, h, i in zip(self.footprints, self.heights_m, self.ids, strict=True)
        ]
        doc = {"type": "FeatureCollection", "name": self.name, "bbox": list(self.bounds)}
        if self.georef is not None:
            doc.update(self.georef.to_json())
        doc["features"] = features
        return doc

    def save(self, path: str | Path) -> Path:
        """Write the city GeoJSON to ``path``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_geojson()), encoding="utf-8")
        return path

    @classmethod
    def from_geojson(cls, doc: object, source: str = "city.geojson") -> City:
        """Read a city FeatureCollection in local metres (georeferenced when it has the
        ``crs`` and ``origin`` members); errors name ``source``."""
        if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
            raise InputError(f"{source}: must be a GeoJSON FeatureCollection")
        features = doc.get("features")
        if not isinstance(features, list):
            raise InputError(f"{source}: features must be a list")
        footprints, heights, ids = [], [], []
        for k, feature in enumerate(features):
            props = (feature or {}).get("properties") or {}
            fid = props.get("id", f"b{k + 1}")
            where = f"{source}: features[{k}] (id '{fid}')"
            height = props.get("height_m")
            if isinstance(height, bool) or not isinstance(height, int | float):
                raise InputError(f"{where}: height_m is required and must be a number, "
                                 f"got {height!r}")
            if not math.isfinite(height) or height <= 0:
                raise InputError(f"{where}: height_m must be a finite number > 0, got {height}")
            try:
                geom = shape(feature["geometry"])
            except Exception as exc:  # noqa: BLE001 - shapely raises many kinds
                raise InputError(f"{where}: geometry is not a valid GeoJSON geometry ({exc})") \
                    from None
            parts = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
            for p, part in enumerate(parts):
                if not isinstance(part, Polygon) or part.is_empty:
                    raise InputError(f"{where}: geometry must be a Polygon or MultiPolygon, "
                                     f"got {geom.geom_type}")
                if not part.is_valid:
                    part = shapely.make_valid(part).buffer(0)
                    if not isinstance(part, Polygon) or part.is_empty:
                        raise InputError(f"{where}: footprint is not a valid polygon")
                footprints.append(part)
                heights.append(float(height))
                ids.append(str(fid) if len(parts) == 1 else f"{fid}.{p + 1}")
        if not footprints:
            raise InputError(f"{source}: the city has no buildings")
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise InputError(f"{source}: building id '{dup}' is used twice")
        bbox = doc.get("bbox")
        if bbox is not None:
            if (not isinstance(bbox, list) or len(bbox) != 4
                    or not all(isinstance(v, int | float) for v in bbox)):
                raise InputError(f"{source}: bbox must be [xmin, ymin, xmax, ymax]")
            bbox = tuple(bbox)
        georef = Georef.from_json(doc, source)
        return cls.from_footprints(footprints, heights, ids, bbox, name=source, georef=georef)

    @classmethod
    def load(cls, path: str | Path) -> City:
        """Read a city GeoJSON file (local metres)."""
        path = Path(path)
        return cls.from_geojson(load_json(path), source=path.name)


def _inflate(footprints: np.ndarray, margin_m: float) -> np.ndarray:
    """The footprints buffered by ``margin_m`` (4 segments per quarter circle), as is when
    ``margin_m`` is 0."""
    return shapely.buffer(footprints, margin_m, quad_segs=4) if margin_m > 0 else footprints


def _clear_of(xyz: np.ndarray, points, tree, roofs: np.ndarray) -> np.ndarray:
    """True for each point ``xyz`` (its 2D ``points``) inside no polygon of ``tree`` below
    that polygon's ``roofs`` height."""
    pts, blds = tree.query(points, predicate="intersects")
    clear = np.ones(len(xyz), dtype=bool)
    clear[pts[xyz[pts, 2] <= roofs[blds]]] = False
    return clear
