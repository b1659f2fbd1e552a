"""A content-addressed cache of control networks and built legs, on disk.

Building the network and the legs of a site is most of the work of a solve, and it
depends only on the city, the terminals, the network settings, the drone and the
geometry code; solver settings do not enter. :func:`cached_flight_data` keys both on a
SHA-256 of exactly those (the city's footprints, heights and ids, the terminals' ids and
positions, every network and drone setting, the sparse-leg setting, and the source code
of the geometry modules), so a changed input never meets stale geometry.

Location: ``$MCTP_CACHE_DIR`` when set, else ``~/.cache/mctp``; one directory per key
under ``geometry/``. Entries are written to a temporary directory and renamed into
place, so concurrent runs never read half an entry. Delete the directory to clear it.
``--no-cache`` on a command, or ``MCTP_NO_CACHE=1`` for every command (the experiment
runner included), builds afresh without reading or writing it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

from mctp.geometry.legs.flight_data import FlightData, sparse_sizes
from mctp.geometry.legs.kernels import KERNEL_MODULES
from mctp.geometry.legs.leg_store import PackedLegs
from mctp.geometry.legs.site import Site
from mctp.geometry.network.control_network import ControlNetwork, network_for
from mctp.geometry.routes.near_routes import straight_time_s
from mctp.geometry.routes.routing import OnDemandRoutes, RouteRefiner

#: Environment variable naming the cache directory.
CACHE_ENV = "MCTP_CACHE_DIR"

#: Environment variable that turns the cache off everywhere (any value but 0).
NO_CACHE_ENV = "MCTP_NO_CACHE"

#: Bumped when the layout of an entry changes.
FORMAT = 2

#: Geometry modules whose source enters every key: those of the network, the routes and
#: the legs, and every module with geometry kernels.
GEOMETRY_MODULES = tuple(dict.fromkeys((
    "mctp.geometry.city.buildings", "mctp.geometry.network.control_network",
    "mctp.geometry.routes.routing", "mctp.geometry.routes.near_routes",
    "mctp.geometry.legs.flight_data", "mctp.geometry.legs.geometry_cache",
    "mctp.geometry.legs.sparse_legs", "mctp.geometry.legs.leg_store",
    "mctp.geometry.legs.kernels", "mctp.geometry.legs.site", *KERNEL_MODULES)))


def cache_dir() -> Path:
    """The cache's root directory (``$MCTP_CACHE_DIR``, else ``~/.cache/mctp``)."""
    root = os.environ.get(CACHE_ENV)
    return Path(root).expanduser() if root else Path.home() / ".cache" / "mctp"


def _code_version() -> str:
    digest = hashlib.sha256(f"format {FORMAT}".encode())
    package = Path(__file__).parents[2]  # mctp/
    for name in GEOMETRY_MODULES:
        path = package.joinpath(*name.split(".")[1:]).with_suffix(".py")
        digest.update(path.read_bytes())
    return digest.hexdigest()


def geometry_key(site: Site, nearest: int | None | str = "auto",
                 station_nearest: int | None | str = "auto") -> str:
    """The SHA-256 key of a site's geometry: everything its network and legs use (the
    sparse sizes as :func:`mctp.geometry.legs.flight_data.sparse_sizes` resolves them)."""
    nearest, station_nearest = sparse_sizes(site, nearest, station_nearest)
    digest = hashlib.sha256(_code_version().encode())
    city = site.city
    digest.update(b"".join(shapely.to_wkb(np.array(city.footprints, dtype=object),
                                          output_dimension=2)))
    digest.update(np.ascontiguousarray(city.heights_m, dtype=np.float64).tobytes())
    terminals = np.ascontiguousarray(site.terminal_xyz, dtype=np.float64)
    digest.update(terminals.tobytes())
    settings = {"ids": list(city.ids), "bounds": list(city.bounds),
                "terminals": list(site.terminal_ids), "n_stations": site.n_stations,
                "network": dataclasses.asdict(site.network),
                "uav": dataclasses.asdict(site.uav), "nearest": nearest,
                "station_nearest": station_nearest}
    digest.update(json.dumps(settings, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def _save(entry: Path, network: ControlNetwork, data: FlightData) -> None:
    """Write an entry atomically (a temporary directory renamed into place)."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=entry.parent))
    try:
        network.save(tmp / "network.npz")
        pairs, offsets, t_s, xyz_m = data.packed_legs().packed()
        np.save(tmp / "leg_pairs.npy", pairs)
        np.save(tmp / "leg_offsets.npy", offsets)
        np.save(tmp / "leg_t.npy", t_s)
        np.save(tmp / "leg_xyz.npy", xyz_m)
        limit = data.routes.source_limit_s
        np.save(tmp / "source_limit_s.npy", np.zeros(0) if limit is None else limit)
        into = data.routes.target_limit_s
        np.save(tmp / "target_limit_s.npy", np.zeros(0) if into is None else into)
        if data.refiner is not None:  # its outlines take a second to make on a big city
            np.save(tmp / "outline_edges.npy", data.refiner.outline_edges)
        np.savez(tmp / "matrices.npz", distance_m=data.distance_m, time_s=data.time_s,
                 route_time_s=data.route_time_s,
                 estimated=(data.estimated if data.estimated is not None
                            else np.zeros((0, 0), dtype=bool)))
        (tmp / "meta.json").write_text(json.dumps(
            {"format": FORMAT, "terminal_ids": list(data.terminal_ids),
             "estimate": data.estimate, "compute_s": data.compute_s,
             "network_s": network.build_s, "written": time.time()}))
        try:
            tmp.rename(entry)
        except OSError:  # another run wrote it first
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _load(entry: Path, site: Site) -> FlightData | None:
    """The flight data of an entry, or ``None`` when it is unreadable."""
    try:
        meta = json.loads((entry / "meta.json").read_text())
        if meta.get("format") != FORMAT or tuple(meta["terminal_ids"]) != site.terminal_ids:
            return None
        network = ControlNetwork.load(entry / "network.npz")
        with np.load(entry / "matrices.npz") as npz:
            distance, times = npz["distance_m"], npz["time_s"]
            route_time, estimated = npz["route_time_s"], npz["estimated"]
        legs = PackedLegs(np.load(entry / "leg_pairs.npy"), np.load(entry / "leg_offsets.npy"),
                          np.load(entry / "leg_t.npy", mmap_mode="r"),
                          np.load(entry / "leg_xyz.npy", mmap_mode="r"))
        limit = np.load(entry / "source_limit_s.npy")
        into = np.load(entry / "target_limit_s.npy")
        edges = entry / "outline_edges.npy"
        outline = np.load(edges) if edges.exists() else None
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None
    limits = site.limits
    refiner = (RouteRefiner(outline, site.city, network.margin_m, limits)
               if outline is not None else
               RouteRefiner.for_city(site.city, network.margin_m,
                                     site.network.corner_offset_m, limits))
    line = straight_time_s(site.terminal_xyz, limits) if limit.size else None
    return FlightData(site.terminal_ids, distance, times, route_time,
                      OnDemandRoutes(network, limit if limit.size else None, line,
                                           into if into.size else None),
                      site.city, limits,
                      0.0, legs, {}, refiner, estimated if estimated.size else None,
                      meta.get("estimate"))


def cached_flight_data(site: Site, progress: bool = False, use_cache: bool = True,
                       nearest: int | None | str = "auto", workers: int | None = None,
                       station_nearest: int | None | str = "auto", check=None
                       ) -> tuple[FlightData, dict]:
    """The flight data of ``site``, from the cache when it holds them.

    Parameters
    ----------
    site
        The site (:class:`~mctp.geometry.legs.site.Site`).
    progress
        Show progress bars while building.
    use_cache
        ``False`` (or ``$MCTP_NO_CACHE`` set): build afresh and do not write the cache.
    nearest, workers, station_nearest
        As for :meth:`FlightData.compute` (``"auto"``: the site's flight data settings).
    check
        Called before the network is built (on a miss), e.g. a scenario's check of its
        terminals against the city.

    Returns
    -------
    flight_data, info
        The flight data, and ``{"cache": "hit" | "miss" | "off", "key", "network_s",
        "routes_s", "legs_s"}`` (the time the network, the routes and the legs took
        here; on a hit, ``legs_s`` is the time to read the entry).
    """
    if os.environ.get(NO_CACHE_ENV, "") not in ("", "0"):
        use_cache = False
    key = geometry_key(site, nearest, station_nearest)
    entry = cache_dir() / "geometry" / key[:40]
    info = {"cache": "off", "key": key[:16]}
    if use_cache:
        t0 = time.perf_counter()
        data = _load(entry, site) if entry.is_dir() else None
        if data is not None:
            info.update(cache="hit", network_s=0.0, routes_s=0.0,
                        legs_s=round(time.perf_counter() - t0, 3))
            return data, info
        info["cache"] = "miss"
    t0 = time.perf_counter()
    if check is not None:
        check()
    network = network_for(site, progress=progress)
    t1 = time.perf_counter()
    data = FlightData.compute(site, network, progress=progress, nearest=nearest,
                              workers=workers, station_nearest=station_nearest)
    info.update(network_s=round(t1 - t0, 3), **(data.stage_s or {}))
    if use_cache:
        _save(entry, network, data)
    return data, info

