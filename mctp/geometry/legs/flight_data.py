"""Flight data between a site's terminals: matrices and leg trajectories.

For terminals ``0 .. t-1`` (stations first, then tasks) this holds the distance and time
matrices that the upper level consumes and ``leg(k, j)``, the smoothed time-optimal
:class:`~mctp.geometry.flight.trajectory.Trajectory` from terminal ``k`` to terminal ``j``
(times from its own departure). :meth:`FlightData.compute` builds legs in bulk (on
several processes when that pays) and fills the matrices from the legs' own durations
and lengths, so plans and trajectories agree; :meth:`FlightData.lazy` fills the matrices
from the network routes (a lower bound) and builds legs only when asked.

Sparse flight data (city scale): with more than :data:`SPARSE_ABOVE_TERMINALS`
terminals, :meth:`FlightData.compute` builds only the legs that can matter (each
terminal's ``nearest`` nearest terminals by the straight-line bound and back, each
task's ``station_nearest`` nearest stations and back, a calibration sample; the
site's flight data settings), grouped by source with one cut Dijkstra search
each (legs into a station: one search backwards from it), and keeps their trajectories packed
(:class:`~mctp.geometry.legs.leg_store.PackedLegs`); no full route table is held. Every other
entry is an *estimate* from the straight-line speed-limit time, ``a t_line + b`` (time)
and ``c t_line + d`` (distance), fitted on half of the calibration sample; its relative
errors on the other half are in :attr:`FlightData.estimate`
(:mod:`mctp.geometry.legs.sparse_legs`). :attr:`FlightData.estimated` says which entries are
estimates, :meth:`FlightData.leg` builds any leg on demand and
:meth:`FlightData.with_built` returns the flight data with given legs' entries replaced
by their built values (what a final plan is re-evaluated on).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from mctp.errors import InputError
from mctp.geometry.city.buildings import City
from mctp.geometry.flight.kinematics import KinematicLimits
from mctp.geometry.flight.trajectory import Trajectory, time_optimal_trajectory
from mctp.geometry.legs import sparse_legs as sparse
from mctp.geometry.legs.kernels import KERNEL_MODULES, LEG_KERNELS
from mctp.geometry.legs.leg_store import PackedLegs
from mctp.geometry.legs.site import Site, UnservableError, unreachable
from mctp.geometry.network.control_network import ControlNetwork, network_for
from mctp.geometry.routes import near_routes as near
from mctp.geometry.routes.routing import (
    OnDemandRoutes,
    RouteRefiner,
    RouteTable,
    best_route,
    flown_route,
)
from mctp.support.kernel_loading import load_now, while_workers_run
from mctp.support.process_pool import fork_pool_allowed
from mctp.support.progress import progress_steps


@dataclass(frozen=True)
class FlightData:
    """Distance and time matrices between terminals, and their leg trajectories.

    Parameters
    ----------
    terminal_ids
        Terminal ids; row and column ``k`` of the matrices is terminal ``k``.
    distance_m, time_s
        ``(t, t)`` flight distance and flight time of each leg (0 on the diagonal).
    route_time_s
        ``(t, t)`` speed-limit time of the polyline each leg flies (its refined route);
        where the leg is estimated, of the network route (dense) or of the straight line
        (sparse).
    routes, city, limits
        What legs are built from.
    refiner
        Refines the network routes into the polylines legs follow
        (:func:`mctp.geometry.routes.routing.best_route`); ``None``: relevelling only.
    estimated
        ``(t, t)`` True where the matrices hold an estimate, not a built leg (``None``:
        nothing estimated).
    estimate
        How estimates are made and how good they are: ``time`` ``[a, b]`` and
        ``distance`` ``[c, d]`` of ``a t_route + b``, the calibration sample's size and
        the relative errors (``*_rel_err_p50``, ``_p95``, ``_max``) on its held-out half.
    stage_s
        Wall times of :meth:`compute`'s stages: ``routes_s`` (Dijkstra) and ``legs_s``
        (refining, smoothing, timing and estimating the legs).
    """

    terminal_ids: tuple[str, ...]
    distance_m: np.ndarray
    time_s: np.ndarray
    route_time_s: np.ndarray
    routes: RouteTable = field(repr=False)
    city: City = field(repr=False)
    limits: KinematicLimits = field(repr=False)
    compute_s: float = 0.0
    _legs: dict = field(default_factory=dict, repr=False, compare=False)
    routes_xyz: dict = field(default_factory=dict, repr=False, compare=False)
    refiner: RouteRefiner | None = field(default=None, repr=False, compare=False)
    estimated: np.ndarray | None = field(default=None, repr=False)
    estimate: dict | None = None
    stage_s: dict | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for name in ("distance_m", "time_s", "route_time_s", "estimated"):
            if getattr(self, name) is not None:
                getattr(self, name).setflags(write=False)

    @property
    def n_estimated(self) -> int:
        """How many matrix entries are estimates."""
        return 0 if self.estimated is None else int(self.estimated.sum())

    @property
    def legs_built(self) -> int:
        """How many leg trajectories have been built so far (bulk and on demand)."""
        return len(self._legs)

    def packed_legs(self) -> PackedLegs:
        """Every leg built so far, packed (:class:`~mctp.geometry.legs.leg_store.PackedLegs`)."""
        if isinstance(self._legs, PackedLegs):
            return self._legs
        pairs = self.built_pairs()
        return PackedLegs.from_legs(pairs, [self._legs[key] for key in pairs])

    def built_pairs(self) -> list[tuple[int, int]]:
        """The ``(k, j)`` pairs whose leg trajectories have been built, sorted."""
        return sorted(self._legs)

    def is_estimated(self, k: int | str, j: int | str) -> bool:
        """Whether the matrices' entry ``(k, j)`` is an estimate."""
        return self.estimated is not None and bool(self.estimated[self.index(k), self.index(j)])

    def with_built(self, pairs) -> FlightData:
        """These flight data with the legs ``pairs`` built and their entries set from them.

        Parameters
        ----------
        pairs
            ``(k, j)`` terminal index pairs; those already built are left as they are.

        Returns
        -------
        FlightData
            ``self`` when no pair was estimated, else a copy sharing the built legs.
        """
        todo = sorted({(int(k), int(j)) for k, j in pairs if k != j and self.is_estimated(k, j)})
        if not todo:
            return self
        self.build_missing(todo)
        distance, times = self.distance_m.copy(), self.time_s.copy()
        estimated = self.estimated.copy()
        for k, j in todo:
            leg = self.leg(k, j)
            distance[k, j], times[k, j] = leg.length_m, leg.duration_s
            estimated[k, j] = False
        return replace(self, distance_m=distance, time_s=times,
                       estimated=estimated if estimated.any() else None)

    @property
    def n_terminals(self) -> int:
        """Number of terminals."""
        return len(self.terminal_ids)

    def index(self, terminal: int | str) -> int:
        """Index of a terminal given by index or id."""
        if isinstance(terminal, str):
            try:
                return self.terminal_ids.index(terminal)
            except ValueError:
                raise InputError(f"unknown terminal '{terminal}'") from None
        return int(terminal)

    def route_xyz(self, k: int | str, j: int | str) -> np.ndarray:
        """The route from terminal ``k`` to ``j`` as an (m, 3) polyline (relevelled)."""
        k, j = self.index(k), self.index(j)
        if (k, j) not in self.routes_xyz:
            self.routes_xyz[(k, j)] = best_route(self.routes, k, j, self._segments_clear,
                                                 self.limits, self.refiner)[0]
        return self.routes_xyz[(k, j)]

    @property
    def _is_clear(self):
        return self.city.prism_index(self.routes.network.margin_m)

    def _segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.city.segments_clear(a, b, self.routes.network.margin_m)

    def build_missing(self, pairs, workers: int | None = None) -> int:
        """Build the legs of ``pairs`` that are not built yet (e.g. a plan's estimated
        legs), grouped by source, on ``workers`` processes (``None``: both cores from
        :data:`PARALLEL_ON_DEMAND_LEGS` legs on; the legs do not depend on it). Built
        here, :data:`PROBED_LEGS` at a time, their route searches run first, several
        terminals a call (:func:`mctp.geometry.legs.sparse_legs.probe_pairs`: the same
        routes, fewer and shorter searches).

        Returns
        -------
        int
            How many legs were built.
        """
        todo = sorted({(int(k), int(j)) for k, j in pairs
                       if k != j and (int(k), int(j)) not in self._legs})
        if workers is None:
            workers = min(os.cpu_count() or 1, 2) if len(todo) >= PARALLEL_ON_DEMAND_LEGS \
                else 1
        if workers <= 1 or not fork_pool_allowed():
            for lo in range(0, len(todo), PROBED_LEGS):
                # their searches first, several terminals a call (the same routes)
                sparse.probe_pairs(self.routes, todo[lo:lo + PROBED_LEGS])
                for k, j in todo[lo:lo + PROBED_LEGS]:
                    self.leg(k, j)
            return len(todo)
        builder = LegBuilder(self.routes, self.city, self.limits, self.refiner)
        for (k, j), (xyz, t_s, xyz_m) in zip(todo, sparse.build_pairs(builder, todo, workers),
                                             strict=True):
            self.routes_xyz[(k, j)] = xyz
            self._legs[(k, j)] = Trajectory(t_s, xyz_m)
        return len(todo)

    def leg(self, k: int | str, j: int | str) -> Trajectory:
        """The trajectory from terminal ``k`` to terminal ``j``, built once and cached."""
        k, j = self.index(k), self.index(j)
        key = (k, j)
        if key not in self._legs:
            self._legs[key] = time_optimal_trajectory(self.route_xyz(k, j), self._is_clear,
                                                      self.limits)
        return self._legs[key]

    @classmethod
    def compute(cls, site: Site, network: ControlNetwork | None = None,
                progress: bool = False, nearest: int | None | str = "auto",
                workers: int | None = None,
                station_nearest: int | None | str = "auto") -> FlightData:
        """Build the legs of ``site`` and the matrices from them.

        Parameters
        ----------
        site, network
            The site (:class:`~mctp.geometry.legs.site.Site`) and its control network
            (built here when ``None``).
        progress
            Show progress bars.
        nearest
            Sparse flight data: build the legs between each terminal and its ``nearest``
            nearest terminals (by the straight-line bound), between each task and its
            ``station_nearest`` nearest stations, and a calibration sample, and estimate
            the rest (see the module docstring). ``None``: build every leg (dense).
            ``"auto"``: the site's ``flight_data.nearest`` above
            :data:`SPARSE_ABOVE_TERMINALS` terminals, else dense (:func:`sparse_sizes`).
        workers
            Processes that search routes and build legs (``None``: both cores when
            there are over :data:`PARALLEL_ABOVE_LEGS` legs to build, or
            :data:`mctp.geometry.routes.routing.PARALLEL_ABOVE_TERMINALS` terminals); the
            result does not depend on it.
        station_nearest
            Sparse flight data: stations whose legs each task has built (``None``: every
            station; ``"auto"``: the site's ``flight_data.station_nearest``).

        Raises
        ------
        UnreachableError
            When a terminal cannot be reached from another on the network.
        UnservableError
            When a task cannot be served within the endurance from any station.
        """
        from mctp.support.compile_notice import announce_compilation

        start = time.perf_counter()
        network = network if network is not None else network_for(site, progress=progress)
        load_now(LEG_KERNELS)  # they load while the searches are prepared
        if network.terminal_ids != site.terminal_ids:
            raise InputError("network: its terminals differ from the scenario's; rebuild it")
        announce_compilation(KERNEL_MODULES, progress)
        t = network.n_terminals
        nearest, station_nearest = sparse_sizes(site, nearest, station_nearest)
        if nearest is not None and nearest < t - 1:
            return cls._sparse(site, network, progress, nearest, station_nearest,
                               workers, start)
        t_routes = time.perf_counter()
        routes = RouteTable.compute(network, alternatives=True, workers=workers)
        route_time = np.array(routes.terminal_time_s)
        _check_reachable(site.terminal_ids, route_time)
        t_legs = time.perf_counter()
        limits = site.limits
        refiner = RouteRefiner.for_city(site.city, network.margin_m,
                                        site.network.corner_offset_m, limits)
        pairs = np.argwhere(~np.eye(t, dtype=bool))
        builder = LegBuilder(routes, site.city, limits, refiner)
        legs, paths = build_legs(builder, pairs, workers, progress)
        distance = np.zeros((t, t))
        times = np.zeros((t, t))
        for (k, j), leg in legs.items():
            distance[k, j], times[k, j] = leg.length_m, leg.duration_s
        bound = route_time.copy()  # built legs: the flown polyline's speed-limit time
        for (k, j), xyz in paths.items():
            bound[k, j] = refiner.time(xyz, limits)
        end = time.perf_counter()
        out = cls(site.terminal_ids, distance, times, bound, routes, site.city,
                  limits, end - start, legs, paths, refiner, None, None,
                  {"routes_s": round(t_legs - t_routes, 3), "legs_s": round(end - t_legs, 3)})
        check_servable(site, out)
        return out

    @classmethod
    def _sparse(cls, site: Site, network: ControlNetwork, progress: bool, nearest: int,
                station_nearest: int | None, workers: int | None, start: float
                ) -> FlightData:
        """:meth:`compute` for sparse flight data (:mod:`mctp.geometry.legs.sparse_legs`)."""
        t = network.n_terminals
        n_s = site.n_stations
        t_routes = time.perf_counter()
        _check_connected(network)
        limits = site.limits
        line = near.straight_time_s(site.terminal_xyz, limits)
        t_legs = time.perf_counter()
        # legs into a station are searched backwards from it (one search per station)
        routes = OnDemandRoutes(network, np.full(t, np.inf), line,
                                      np.r_[np.ones(n_s), np.full(t - n_s, np.inf)])
        # its link matrices (numpy, which releases the GIL) are made meanwhile
        preparing = threading.Thread(target=routes.prepare, name="mctp-link-matrices")
        preparing.start()
        refiner = RouteRefiner.for_city(site.city, network.margin_m,
                                        site.network.corner_offset_m, limits)
        # nearest by the straight-line bound: no search needed to rank (see sparse_legs)
        build, calibration = sparse.legs_to_build(line, n_s, nearest, station_nearest)
        builder = LegBuilder(routes, site.city, limits, refiner)
        jobs = sparse.leg_jobs(build, line, n_s, near.FIRST_LIMIT_FACTOR,
                               near.FIRST_LIMIT_PLUS_S)
        preparing.join()  # before the workers fork
        results = sparse.build_by_job(builder, jobs, workers, progress)
        distance, times = np.zeros((t, t)), np.zeros((t, t))
        bound = line.copy()  # estimated legs: the straight-line bound
        pairs = [job.pairs for job in jobs]
        for p, (_, _, _, _, length, duration, flown) in zip(pairs, results, strict=True):
            distance[p[:, 0], p[:, 1]], times[p[:, 0], p[:, 1]] = length, duration
            bound[p[:, 0], p[:, 1]] = flown
        counts = np.concatenate([r[1] for r in results]) if results else np.zeros(0, int)
        legs = PackedLegs(np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64),
                          np.r_[0, np.cumsum(counts)].astype(np.int64),
                          np.concatenate([r[2] for r in results]) if results else np.zeros(0),
                          np.concatenate([r[3] for r in results]) if results
                          else np.zeros((0, 3)))
        del results
        estimate = sparse.calibrate(line, times, distance, calibration)
        estimate["basis"] = "straight-line speed-limit time"
        estimate.update(nearest=nearest, station_nearest=station_nearest)
        estimated = ~build
        np.fill_diagonal(estimated, False)
        a, b = estimate["time"]
        c, d = estimate["distance"]
        # an estimate never undercuts the straight-line bound (no leg is faster)
        times[estimated] = np.maximum(a * line[estimated] + b, line[estimated])
        distance[estimated] = c * line[estimated] + d
        end = time.perf_counter()
        out = cls(site.terminal_ids, distance, times, bound, routes, site.city,
                  limits, end - start, legs, {}, refiner,
                  estimated if estimated.any() else None, estimate,
                  {"routes_s": round(t_legs - t_routes, 3), "legs_s": round(end - t_legs, 3)})
        check_servable(site, out)
        return out

    @classmethod
    def lazy(cls, site: Site, network: ControlNetwork | None = None,
             progress: bool = False, pairs: list[tuple[int, int]] | None = None
             ) -> FlightData:
        """Route every terminal pair now (or only ``pairs``, e.g. for one leg); build leg
        trajectories only when asked."""
        start = time.perf_counter()
        network = network if network is not None else network_for(site, progress=progress)
        load_now(LEG_KERNELS)  # they load while the searches are prepared
        if network.terminal_ids != site.terminal_ids:
            raise InputError("network: its terminals differ from the scenario's; rebuild it")
        routes = RouteTable.compute(network, alternatives=True)
        route_time = np.array(routes.terminal_time_s)
        if pairs is None:
            pairs = [(k, j) for k in range(network.n_terminals)
                     for j in range(network.n_terminals) if k != j]
        _check_reachable(site.terminal_ids, route_time, pairs)
        limits = site.limits
        lengths = np.zeros_like(route_time)
        paths: dict = {}
        margin = network.margin_m

        def segments_clear(a, b):
            return site.city.segments_clear(a, b, margin)

        refiner = RouteRefiner.for_city(site.city, margin, site.network.corner_offset_m, limits)
        for k, j in pairs:
            xyz, route_time[k, j] = best_route(routes, k, j, segments_clear, limits, refiner)
            paths[(k, j)] = xyz
            lengths[k, j] = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
        return cls(site.terminal_ids, lengths, route_time.copy(), route_time, routes,
                   site.city, limits, time.perf_counter() - start, routes_xyz=paths,
                   refiner=refiner)


#: :meth:`FlightData.compute` is sparse above this many terminals (``nearest="auto"``).
SPARSE_ABOVE_TERMINALS = 100


#: The default sparse sizes by the number of tasks: ``(up to this many tasks, nearest,
#: station_nearest)``, the first that holds (``None``: any number). Up to 200 tasks
#: 10 + 3 builds the fewest legs for a mean F within the seeds' own spread of the dense
#: pipeline's (``benchmarks/scale.py --nearest K --station-nearest S``); the few legs of
#: a plan beyond them are built on demand with short searches. Above, fewer legs up front
#: cost more than they save (the hold loop builds the far legs it needs, one search
#: each) and give a worse F, so the sizes stay 20 + 5.
SPARSE_SIZES = ((200, 10, 3), (None, 20, 5))


def sized_sparse_sizes(n_tasks: int) -> tuple[int, int]:
    """The default ``(nearest, station_nearest)`` for ``n_tasks`` tasks
    (:data:`SPARSE_SIZES`)."""
    for most, nearest, station_nearest in SPARSE_SIZES:
        if most is None or n_tasks <= most:
            return nearest, station_nearest
    raise AssertionError("SPARSE_SIZES ends with a row for any size")


def sparse_sizes(site: Site, nearest: int | None | str = "auto",
                 station_nearest: int | None | str = "auto") -> tuple[int | None, int | None]:
    """The ``nearest`` and ``station_nearest`` that :meth:`FlightData.compute` uses.

    ``"auto"`` takes the site's flight data settings, or where they are unset the sizes
    for its number of tasks (:func:`sized_sparse_sizes`; ``nearest`` only
    above :data:`SPARSE_ABOVE_TERMINALS` terminals; dense, ``None``, at or below);
    ``nearest`` at or above the terminals less one is dense too.
    """
    settings = site.flight_data
    t = len(site.terminal_ids)
    sized = sized_sparse_sizes(site.n_tasks)
    if nearest == "auto":
        nearest = (sized[0] if settings.nearest is None else settings.nearest) \
            if t > SPARSE_ABOVE_TERMINALS else None
    if station_nearest == "auto":
        station_nearest = sized[1] if settings.station_nearest is None \
            else settings.station_nearest
    if nearest is not None and nearest >= t - 1:
        nearest = None
    if nearest is None:
        station_nearest = None
    return nearest, station_nearest


#: Legs are built on several processes from this many on (``workers=None``).
PARALLEL_ABOVE_LEGS = 3000

#: :meth:`FlightData.build_missing` builds on several processes from this many legs on.
PARALLEL_ON_DEMAND_LEGS = 60

#: :meth:`FlightData.build_missing` runs the searches of this many legs at a time
#: before building them (:func:`mctp.geometry.legs.sparse_legs.probe_pairs`; their searches
#: stay within the :data:`mctp.geometry.routes.routing.ON_DEMAND_ROWS` that a table keeps).
PROBED_LEGS = 16


class LegBuilder:
    """Builds the leg between two terminals: its refined route and its trajectory.

    Parameters
    ----------
    routes
        The route table.
    city
        The buildings.
    limits
        Kinematic limits.
    refiner
        Route refiner (``None``: relevelling only).
    """

    def __init__(self, routes: RouteTable, city: City, limits: KinematicLimits,
                 refiner: RouteRefiner | None) -> None:
        self.routes, self.city, self.limits, self.refiner = routes, city, limits, refiner
        self.margin_m = routes.network.margin_m
        self.clearance = city.prism_index(self.margin_m)

    def route(self, k: int, j: int) -> np.ndarray:
        """The polyline flown from terminal ``k`` to ``j``."""
        return best_route(self.routes, k, j, self.clearance.segments_clear, self.limits,
                          self.refiner)[0]

    def __call__(self, k: int, j: int) -> tuple[np.ndarray, Trajectory]:
        """The route polyline and the trajectory from terminal ``k`` to ``j``."""
        xyz = self.route(k, j)
        return xyz, time_optimal_trajectory(xyz, self.clearance, self.limits)

    def build(self, k: int, j: int) -> tuple[np.ndarray, Trajectory, float]:
        """:meth:`__call__` and the speed-limit time of the route polyline (as
        :meth:`mctp.geometry.routes.routing.RouteRefiner.time`, or ``polyline_time_s`` without
        a refiner)."""
        xyz, _, flown = flown_route(self.routes, k, j, self.clearance.segments_clear,
                                    self.limits, self.refiner)
        return xyz, time_optimal_trajectory(xyz, self.clearance, self.limits), flown


_WORKER_BUILDER: LegBuilder | None = None


def _build_chunk(pairs: np.ndarray) -> list:
    """Worker side of :func:`build_legs`: plain arrays, cheap to send back."""
    out = []
    for k, j in pairs:
        xyz, leg = _WORKER_BUILDER(int(k), int(j))
        out.append((xyz, leg.t_s, leg.xyz_m))
    return out


def build_legs(builder: LegBuilder, pairs: np.ndarray, workers: int | None = None,
               progress: bool = False, chunk: int = 500) -> tuple[dict, dict]:
    """Build the legs ``pairs`` (``(p, 2)`` terminal indices), on ``workers`` processes.

    Every leg is computed the same way wherever it is built, so the answer does not
    depend on ``workers``. Processes are forked (they share the route table and the city
    with the parent); where that is unsafe
    (:func:`mctp.support.process_pool.fork_pool_allowed`) the legs are built here.

    Returns
    -------
    legs, routes
        ``{(k, j): Trajectory}`` and ``{(k, j): route polyline}``.
    """
    global _WORKER_BUILDER
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if workers is None:
        workers = min(os.cpu_count() or 1, 2) if len(pairs) >= PARALLEL_ABOVE_LEGS else 1
    legs: dict = {}
    routes: dict = {}
    chunks = [pairs[lo:lo + chunk] for lo in range(0, len(pairs), chunk)]
    if workers > 1 and len(chunks) > 1 and fork_pool_allowed():
        # the first leg here: on a first run it compiles the numba kernels once, in this
        # process, and the forked workers inherit them (else each compiles its own copy)
        k0, j0 = pairs[0].tolist()
        routes[(k0, j0)], legs[(k0, j0)] = builder(k0, j0)
        chunks = [pairs[lo:lo + chunk] for lo in range(1, len(pairs), chunk)]
        _WORKER_BUILDER = builder
        try:
            with mp.get_context("fork").Pool(workers) as pool, while_workers_run():
                done = pool.imap(_build_chunk, chunks)
                for part, result in zip(chunks, progress_steps(
                        done, "building leg trajectories", enabled=progress,
                        total=len(chunks)), strict=True):
                    for (k, j), (xyz, t_s, xyz_m) in zip(part.tolist(), result, strict=True):
                        routes[(k, j)] = xyz
                        legs[(k, j)] = Trajectory(t_s, xyz_m)
        finally:
            _WORKER_BUILDER = None
        return legs, routes
    for k, j in progress_steps(pairs.tolist(), "building leg trajectories", enabled=progress):
        routes[(k, j)], legs[(k, j)] = builder(k, j)
    return legs, routes


def _check_reachable(ids: tuple[str, ...], route_time: np.ndarray,
                     pairs: list[tuple[int, int]] | None = None) -> None:
    """Raise :class:`~mctp.geometry.legs.site.UnreachableError` when a terminal of
    ``pairs`` (``None``: of any pair) cannot reach the other."""
    if pairs is None:
        bad = np.argwhere(~np.isfinite(route_time))
        pairs = [tuple(map(int, bad[0]))] if len(bad) else []
    for k, j in pairs:
        if not np.isfinite(route_time[k, j]):
            raise unreachable(ids[k], ids[j])


def _check_connected(network: ControlNetwork) -> None:
    """Raise :class:`~mctp.geometry.legs.site.UnreachableError` unless every terminal of
    ``network`` can reach every other
    (:func:`~mctp.geometry.routes.near_routes.disconnected_pair`)."""
    pair = near.disconnected_pair(network)
    if pair is not None:
        raise unreachable(*(network.terminal_ids[k] for k in pair))


def check_servable(site: Site, data: FlightData) -> None:
    """Raise :class:`~mctp.geometry.legs.site.UnservableError` when a task cannot be served
    in one sortie from and back to any station."""
    n_s = site.n_stations
    out_t = data.time_s[:n_s, n_s:].min(axis=0)
    back_t = data.time_s[n_s:, :n_s].min(axis=1)
    endurance = site.uav.endurance_s
    for k, work_s in enumerate(site.work_s):
        need = out_t[k] + work_s + back_t[k]
        if need > endurance:
            raise UnservableError(
                k, site.terminal_ids[n_s + k],
                f"no drone can serve it within endurance_s = {endurance:g} s; the best round "
                f"trip from a station needs {need:.1f} s")


def flight_summary(data: FlightData) -> dict:
    """Counts and min / mean / max of the legs' times and distances (``mctp flight-data``);
    for sparse flight data also ``sparse``: its sizes, the legs built and the entries
    estimated."""
    off = ~np.eye(data.n_terminals, dtype=bool)
    sparse_part = {}
    if data.estimate is not None:
        sparse_part = {"sparse": {"nearest": data.estimate.get("nearest"),
                                  "station_nearest": data.estimate.get("station_nearest"),
                                  "legs_built": data.legs_built,
                                  "estimated": data.n_estimated}}
    return {"terminals": data.n_terminals, "legs": int(off.sum()), **sparse_part,
            "time_s": {"min": round(float(data.time_s[off].min()), 2),
                       "mean": round(float(data.time_s[off].mean()), 2),
                       "max": round(float(data.time_s[off].max()), 2)},
            "distance_m": {"min": round(float(data.distance_m[off].min()), 1),
                           "mean": round(float(data.distance_m[off].mean()), 1),
                           "max": round(float(data.distance_m[off].max()), 1)},
            "compute_s": round(data.compute_s, 3)}
