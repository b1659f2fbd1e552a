"""Import buildings from a triangle mesh (OBJ, STL, PLY, GLB, glTF) and export a city as one.

The mesh is read with trimesh in metres. Every connected component becomes a building: its
footprint is the union of its triangles projected to the ground (so an L-shaped or
courtyard building keeps its shape), simplified by ``simplify_m``, and its height is its
highest vertex above the ground, which is the lowest vertex of the whole file (or
``ground_z``). x and y are kept as they are.

``up="z"`` takes z as up; ``up="y"`` takes y as up, the glTF convention, and maps a point
``(x, y, z)`` to ``(x, -z, y)``, so glTF's -z (forward) becomes north. The default is
``"y"`` for ``.glb``/``.gltf`` and ``"z"`` for the other formats.

Ids: when the file holds several named geometries (a glTF scene, say) a building is
named after its node, with ``.1``, ``.2`` ... when a node holds several components;
otherwise the buildings are ``m1 .. mn``. trimesh merges OBJ objects into one geometry, so
OBJ and STL files always give ``m1 .. mn``.

Limitations: components that touch (share vertices) merge into one building with the
highest roof of the two; a terrain mesh joined to its buildings becomes a single building;
flat components (under ``min_height_m``, e.g. a ground plane) are dropped.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Polygon

from mctp.errors import InputError
from mctp.geometry.city.buildings import City
from mctp.geometry.city.importers.osm import (
    MIN_FOOTPRINT_AREA_M2,
    ImportReport,
    MissingDependencyError,
    check_file,
    footprint_parts,
    one_line,
    require,
)

if TYPE_CHECKING:
    import trimesh

#: Mesh formats that are read and written.
MESH_SUFFIXES = (".obj", ".stl", ".glb", ".gltf", ".ply")

#: Components lower than this (m) are dropped as ground or clutter.
MIN_MESH_HEIGHT_M = 0.5

#: Tolerance (m) of the simplification of a mesh footprint.
SIMPLIFY_M = 0.01

#: Grid (m) the projected triangles are snapped to before their union.
_UNION_GRID_M = 1e-4

_Y_UP_SUFFIXES = (".glb", ".gltf")


def _trimesh() -> ModuleType:
    return require("trimesh", "trimesh", "reading and writing meshes")


def default_up(path: str | Path) -> str:
    """``"y"`` for glTF/GLB files (their convention), ``"z"`` for the other formats."""
    return "y" if Path(path).suffix.lower() in _Y_UP_SUFFIXES else "z"


def _check_up(up: str, source: str) -> str:
    if up not in ("y", "z"):
        raise InputError(f"{source}: up must be 'y' or 'z', got {up!r}")
    return up


def import_mesh(path: str | Path, *, up: str | None = None, ground_z: float | None = None,
                min_height_m: float = MIN_MESH_HEIGHT_M,
                min_area_m2: float = MIN_FOOTPRINT_AREA_M2,
                simplify_m: float = SIMPLIFY_M,
                name: str | None = None) -> tuple[City, ImportReport]:
    """Read a mesh file into a City, one building per connected component.

    Parameters
    ----------
    path
        An ``.obj``, ``.stl``, ``.ply``, ``.glb`` or ``.gltf`` file in metres.
    up
        ``"z"`` or ``"y"``: the axis that points up; by default ``"y"`` for glTF/GLB and
        ``"z"`` for the others.
    ground_z
        The ground level (in the up axis); the lowest vertex by default.
    min_height_m
        Components lower than this above the ground are dropped.
    min_area_m2
        Footprint parts smaller than this are dropped.
    simplify_m
        Tolerance of the footprint simplification (0 to keep every vertex).
    name
        The city's name; the file name by default.

    Returns
    -------
    tuple of (City, ImportReport)
        The city and the counts.

    Raises
    ------
    InputError
        When the file is missing or unreadable, trimesh is missing, or no building is left.
    """
    path = check_file(path)
    source = path.name
    up = _check_up(default_up(path) if up is None else up, source)
    tm = _trimesh()
    try:
        scene = tm.load_scene(str(path))
    except ModuleNotFoundError as exc:
        raise MissingDependencyError(
            f"{source}: cannot read the mesh: trimesh needs the '{exc.name}' library for it; "
            f"install it with 'pip install {exc.name}' (or check that the file is a valid "
            f"{path.suffix} file)") from None
    except Exception as exc:  # noqa: BLE001 - trimesh raises many kinds on bad files
        raise InputError(f"{source}: cannot read the mesh: {type(exc).__name__}: "
                         f"{one_line(exc)}") from None

    named: list[tuple[str, np.ndarray, np.ndarray]] = []
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, tm.Trimesh) or len(geom.faces) == 0:
            continue
        vertices = tm.transformations.transform_points(geom.vertices, transform)
        if up == "y":
            vertices = np.column_stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]])
        named.append((str(node), vertices, np.asarray(geom.faces)))
    if not named:
        raise InputError(f"{source}: no buildings (the file has no triangles)")
    if ground_z is None:
        ground_z = min(float(v[:, 2].min()) for _, v, _ in named)
    use_names = len(named) > 1

    footprints: list[Polygon] = []
    heights: list[float] = []
    ids: list[str] = []
    n_components = dropped_small = dropped_invalid = 0
    for node, vertices, faces in named:
        mesh = tm.Trimesh(vertices=vertices, faces=faces, process=False)
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        components = mesh.split(only_watertight=False)
        n_components += len(components)
        parts_of_node: list[tuple[Polygon, float]] = []
        for component in components:
            height = float(component.vertices[:, 2].max()) - ground_z
            if height < min_height_m:
                dropped_small += 1
                continue
            footprint = _projected_footprint(component.vertices, component.faces, simplify_m)
            parts, _, n_small = footprint_parts(footprint, min_area_m2=min_area_m2)
            dropped_small += n_small
            dropped_invalid += not parts and n_small == 0
            parts_of_node += [(part, height) for part in parts]
        for p, (part, height) in enumerate(parts_of_node):
            footprints.append(part)
            heights.append(height)
            if use_names:
                ids.append(node if len(parts_of_node) == 1 else f"{node}.{p + 1}")
            else:
                ids.append(f"m{len(ids) + 1}")
    if not footprints:
        raise InputError(f"{source}: no buildings left after dropping {dropped_small} "
                         f"components that are too low or too small")
    city = City.from_footprints(footprints, heights, _unique(ids), name=name or source)
    report = ImportReport(
        source=source, features=n_components, buildings=len(city),
        heights_from_geometry=len(city), dropped_invalid=dropped_invalid,
        dropped_small=dropped_small)
    return city, report


def _projected_footprint(vertices: np.ndarray, faces: np.ndarray, simplify_m: float,
                         ) -> shapely.Geometry:
    """Union of the triangles projected to the ground, simplified."""
    tri = np.asarray(vertices)[np.asarray(faces)][:, :, :2]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    tri = tri[area > 1e-8]
    if len(tri) == 0:
        return Polygon()
    rings = np.concatenate([tri, tri[:, :1]], axis=1)
    union = shapely.union_all(shapely.polygons(rings), grid_size=_UNION_GRID_M)
    if simplify_m > 0:
        union = shapely.simplify(union, simplify_m, preserve_topology=True)
    return union


def _unique(ids: list[str]) -> list[str]:
    """Make ids unique by appending ``~2``, ``~3`` ... to repeats."""
    seen: set[str] = set()
    out = []
    for i in ids:
        candidate, n = i, 1
        while candidate in seen:
            n += 1
            candidate = f"{i}~{n}"
        seen.add(candidate)
        out.append(candidate)
    return out


# ---------------------------------------------------------------------- export


def _prism(footprint: Polygon, height: float) -> trimesh.Trimesh:
    """A watertight prism: ``footprint`` extruded from z = 0 to ``height``."""
    tm = _trimesh()
    if not hasattr(shapely, "constrained_delaunay_triangles"):  # shapely < 2.1
        return tm.creation.extrude_polygon(footprint, float(height))
    tris = shapely.constrained_delaunay_triangles(footprint)
    corners = shapely.get_coordinates(tris).reshape(-1, 4, 2)[:, :3]
    vertices, inverse = np.unique(corners.reshape(-1, 2), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces = np.where((cross < 0)[:, None], faces[:, ::-1], faces)  # all counter-clockwise
    faces = faces[np.abs(cross) > 0]
    return tm.creation.extrude_triangulation(vertices, faces, float(height))


def _to_up(mesh: trimesh.Trimesh, up: str) -> trimesh.Trimesh:
    if up == "y":  # (x, y, z) z-up -> (x, z, -y) y-up
        v = mesh.vertices
        mesh.vertices = np.column_stack([v[:, 0], v[:, 2], -v[:, 1]])
    return mesh


def city_to_mesh(city: City, *, up: str = "z") -> trimesh.Trimesh:
    """One mesh of all the buildings, each footprint extruded from 0 to its height.

    Parameters
    ----------
    city
        The city.
    up
        ``"z"`` (default) or ``"y"`` for the up axis of the result.

    Returns
    -------
    trimesh.Trimesh
        The buildings as watertight prisms (one connected component each).
    """
    tm = _trimesh()
    up = _check_up(up, city.name)
    prisms = [_prism(p, h) for p, h in zip(city.footprints, city.heights_m, strict=True)]
    return _to_up(tm.util.concatenate(prisms), up)


def city_to_scene(city: City, *, up: str = "z") -> trimesh.Scene:
    """A scene with one geometry and node per building, named by its id.

    Parameters
    ----------
    city
        The city.
    up
        ``"z"`` (default) or ``"y"`` for the up axis of the result.

    Returns
    -------
    trimesh.Scene
        The buildings as watertight prisms.
    """
    tm = _trimesh()
    up = _check_up(up, city.name)
    scene = tm.Scene()
    for poly, height, bid in zip(city.footprints, city.heights_m, city.ids, strict=True):
        scene.add_geometry(_to_up(_prism(poly, height), up), geom_name=bid, node_name=bid)
    return scene


def export_city_mesh(city: City, path: str | Path, *, up: str | None = None) -> Path:
    """Write the city as a mesh file; the format follows the suffix.

    GLB, glTF and OBJ files hold one named object per building (glTF nodes keep the
    building ids through :func:`import_mesh`); STL and PLY files hold one mesh.

    Parameters
    ----------
    city
        The city.
    path
        An ``.obj``, ``.stl``, ``.ply``, ``.glb`` or ``.gltf`` path.
    up
        The up axis to write; by default ``"y"`` for glTF/GLB and ``"z"`` for the others.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path.name}: unknown mesh format '{suffix}'; supported: "
                         f"{', '.join(MESH_SUFFIXES)}")
    up = _check_up(default_up(path) if up is None else up, path.name)
    if suffix in (".glb", ".gltf", ".obj"):
        geometry = city_to_scene(city, up=up)
    else:
        geometry = city_to_mesh(city, up=up)
    path.parent.mkdir(parents=True, exist_ok=True)
    geometry.export(str(path))
    return path
