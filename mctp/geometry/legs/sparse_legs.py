"""Which legs sparse flight data builds, how it builds them, and how it estimates the rest.

Sparse flight data (city scale, :meth:`mctp.geometry.legs.flight_data.FlightData.compute`)
builds, for every terminal, the legs to and from its ``nearest`` nearest terminals, and
for every task the legs to and from its ``station_nearest`` nearest stations (where a
sortie that needs a battery swap lands and takes off again), plus a calibration sample
of the other legs. *Nearest* is by the straight-line speed-limit time
(:func:`mctp.geometry.routes.near_routes.straight_time_s`), which needs no search: at city
scale nearly all of a terminal's nearest by route time are among its nearest by that
bound, and the legs where the two disagree most (a building in the way of a short hop:
the estimate is worst there) are the ones it ranks near, so they are built. The legs
are built grouped by their source terminal: one Dijkstra per source, cut just beyond its
farthest target (:class:`mctp.geometry.routes.routing.OnDemandRoutes`), so no full
route table is ever held. Every other matrix entry is the calibrated estimate
``a t_line + b`` (time) and ``c t_line + d`` (distance) of the straight-line speed-limit
time ``t_line`` (:func:`mctp.geometry.routes.near_routes.straight_time_s`), fitted by
least squares on half of the calibration sample; its relative errors on the other half
are reported.
"""

from __future__ import annotations

import math
import mmap
import multiprocessing as mp
import os
from typing import NamedTuple

import numpy as np

from mctp.geometry.routes.near_routes import FIRST_LIMIT_FACTOR, FIRST_LIMIT_PLUS_S, rung_s
from mctp.geometry.routes.routing import REFINE_ABOVE_BOUND
from mctp.support.kernel_loading import while_workers_run
from mctp.support.process_pool import fork_pool_allowed
from mctp.support.progress import progress_steps

#: Estimated legs that sparse flight data builds anyway to calibrate the estimate.
CALIBRATION_LEGS = 200

#: Calibration legs are drawn this many per source terminal: few sources, so few
#: searches over most of the network (each costs about as much as 50 near legs).
CALIBRATION_PER_SOURCE = 40

#: Legs are built on several processes from this many on (``workers=None``).
PARALLEL_ABOVE_LEGS = 3000


def legs_to_build(rank_time: np.ndarray, n_stations: int, nearest: int | None,
                  station_nearest: int | None = None,
                  calibration_legs: int = CALIBRATION_LEGS, seed: int = 0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Which legs sparse flight data builds, and its calibration sample.

    Parameters
    ----------
    rank_time
        ``(t, t)`` times that rank the terminals (the straight-line bound; ``inf``: never
        built unless the reverse leg is).
    n_stations
        Terminals ``0 .. n_stations - 1`` are stations.
    nearest
        Each terminal's legs to and from its ``nearest`` nearest terminals by
        ``rank_time`` are built; ``None``: every leg.
    station_nearest
        Each task's legs to and from its ``station_nearest`` nearest stations by
        ``rank_time`` are built; ``None``: every leg from or to a station.
    calibration_legs, seed
        Size of the random sample of the other legs that is built too, drawn
        :data:`CALIBRATION_PER_SOURCE` from each of a few random source terminals to
        tasks (a leg into a station is searched backwards from it, and a far one would
        make that station's search span the city).

    Returns
    -------
    build, calibration
        ``(t, t)`` boolean mask (the diagonal is False), and the calibration sample (flat
        indices into the matrix, within ``build``) in the order it was drawn.
    """
    t = rank_time.shape[0]
    off = ~np.eye(t, dtype=bool)
    if nearest is None or nearest >= t - 1:
        return off, np.zeros(0, dtype=np.int64)
    if nearest < 1:
        raise ValueError(f"flight data: nearest must be at least 1, got {nearest}")
    ranked = np.where(off, rank_time, np.inf)
    near = np.argpartition(ranked, nearest - 1, axis=1)[:, :nearest]
    build = np.zeros((t, t), dtype=bool)
    build[np.repeat(np.arange(t), nearest), near.ravel()] = True
    if station_nearest is None:
        build[:n_stations, :] = True
        build[:, :n_stations] = True
    elif station_nearest > 0 and n_stations > 0:
        s = min(station_nearest, n_stations)
        tasks = np.arange(n_stations, t)
        to_station = ranked[n_stations:, :n_stations]
        close = np.argpartition(to_station, s - 1, axis=1)[:, :s]
        build[np.repeat(tasks, s), close.ravel()] = True
    build |= build.T
    build &= off
    build &= np.isfinite(rank_time) | build.T  # never a pair ranked out (inf)
    rng = np.random.default_rng(seed)
    rest = ~build & off
    rest[:, :n_stations] = False  # legs into a station: its search would span the city
    sample: list[int] = []
    for k in rng.permutation(t):
        if len(sample) >= calibration_legs:
            break
        targets = np.flatnonzero(rest[k])
        if len(targets):
            take = rng.permutation(targets)[:min(CALIBRATION_PER_SOURCE,
                                                 calibration_legs - len(sample))]
            sample += (k * t + take).tolist()
    sample_arr = np.array(sample, dtype=np.int64)
    build.flat[sample_arr] = True
    return build, sample_arr


def calibrate(basis: np.ndarray, times: np.ndarray, distance: np.ndarray,
              sample: np.ndarray) -> dict:
    """Fit the estimates ``a x + b`` of leg time and distance on a built sample.

    The first half of ``sample`` (flat indices of built legs) is fitted by least squares
    on ``basis`` (``x``), the second half measures the relative errors; fewer than 4 legs
    give ``a = median(y / x), b = 0``.
    """
    x = basis.flat[sample]
    half = len(sample) // 2
    out: dict = {"calibration_legs": int(len(sample))}
    for name, y in (("time", times.flat[sample]), ("distance", distance.flat[sample])):
        if half >= 2:
            a, b = np.polyfit(x[:half], y[:half], 1)
        else:
            ratio = y / np.maximum(x, 1e-9)
            a, b = (float(np.median(ratio)) if len(ratio) else 1.0), 0.0
        out[name] = [float(a), float(b)]
        test = slice(half, None) if half >= 2 else slice(None)
        err = np.abs(a * x[test] + b - y[test]) / np.maximum(y[test], 1e-9)
        if len(err):
            out[f"{name}_rel_err_p50"] = float(np.median(err))
            out[f"{name}_rel_err_p95"] = float(np.quantile(err, 0.95))
            out[f"{name}_rel_err_max"] = float(err.max())
    return out


class LegJob(NamedTuple):
    """Legs that one cut search serves: from ``terminal`` to each of ``others``, or with
    ``backwards`` from each of ``others`` into ``terminal`` (a search on the reversed
    links, :meth:`mctp.geometry.routes.routing.OnDemandRoutes.search_to`); ``limit`` is where the
    search starts (:func:`search_jobs` doubles it until every leg is reached)."""

    terminal: int
    others: np.ndarray
    limit: float
    backwards: bool = False

    @property
    def pairs(self) -> np.ndarray:
        """``(len(others), 2)`` the legs' ``(from, to)`` terminal pairs."""
        mine = np.full(len(self.others), self.terminal)
        return np.column_stack([self.others, mine] if self.backwards
                               else [mine, self.others]).astype(np.int64)


def leg_jobs(build: np.ndarray, bound: np.ndarray, n_backwards: int, first_factor: float,
             first_plus_s: float) -> list[LegJob]:
    """The searches that build the legs of ``build``.

    Legs into terminals ``0 .. n_backwards - 1`` (the stations) are searched backwards
    from them, one search per station for all its legs in; every other leg from its
    source, one search per source. A search's first limit is ``first_factor`` times the
    straight-line bound of its farthest leg plus ``first_plus_s``. The backward jobs
    (the widest searches) come first.
    """
    jobs = []
    for j in range(min(n_backwards, build.shape[0])):
        sources = np.flatnonzero(build[:, j])
        if len(sources):
            jobs.append(LegJob(j, sources, float(first_factor * bound[sources, j].max()
                                                 + first_plus_s), True))
    for k in range(build.shape[0]):
        targets = np.flatnonzero(build[k, n_backwards:]) + n_backwards
        if len(targets):
            jobs.append(LegJob(k, targets, float(first_factor * bound[k, targets].max()
                                                 + first_plus_s)))
    return jobs


def build_job(builder, job: LegJob, limit: float) -> tuple:
    """Build the legs of ``job`` with its one cut search, searched up to ``limit``.

    ``builder`` is a :class:`mctp.geometry.legs.flight_data.LegBuilder` whose route table is
    on demand with per-terminal limits; the limit that reaches every leg is recorded in
    it (``source_limit_s[terminal]``, or ``target_limit_s`` backwards), so a later
    rebuild of any of these legs searches the same way.

    Returns
    -------
    tuple
        ``(limit, counts, t_s, xyz_m, length_m, duration_s, route_time_s)``: the search
        limit, each leg's sample count, the legs' samples one after another, and each
        leg's length, duration and its flown polyline's speed-limit time.
    """
    table = builder.routes
    (table.target_limit_s if job.backwards else table.source_limit_s)[job.terminal] = limit
    t_parts, xyz_parts, durations, bounds = [], [], [], []
    for k, j in job.pairs.tolist():
        _, leg, flown = builder.build(k, j)
        t_parts.append(leg.t_s)
        xyz_parts.append(leg.xyz_m)
        durations.append(leg.duration_s)
        bounds.append(flown)
    table.forget(job.terminal, job.backwards)
    counts = np.array([len(t) for t in t_parts], dtype=np.int64)
    xyz_all = np.concatenate(xyz_parts)
    return (limit, counts, np.concatenate(t_parts), xyz_all, leg_lengths(xyz_all, counts),
            np.array(durations), np.array(bounds))


def leg_lengths(xyz: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Each leg's :attr:`~mctp.geometry.flight.trajectory.Trajectory.length_m` (to the bit),
    of legs whose samples (``counts`` each) lie one after another in ``xyz``."""
    d = xyz[1:] - xyz[:-1]
    step = np.sqrt(np.add.reduce(d * d, axis=1))
    ends = np.cumsum(counts)
    return np.array([step[end - count:end - 1].sum() for count, end
                     in zip(counts.tolist(), ends.tolist(), strict=True)])


_WORKER_BUILDER = None


def _reached(table, job: LegJob, limit: float) -> bool:
    if job.backwards:
        return bool(np.isfinite(table.search_to(job.terminal, limit)[0][job.others]).all())
    return bool(np.isfinite(table.search(job.terminal, limit)[0][job.others]).all())


#: Searches are cut on the ladder ``2 ** (i / CUT_RUNGS)`` s (finer than the limits'
#: :func:`~mctp.geometry.routes.near_routes.rung_s`).
CUT_RUNGS = 16


def cut_rung(seconds: float) -> float:
    """``seconds`` rounded up to the ladder of :data:`CUT_RUNGS`."""
    return 2.0 ** (math.ceil(CUT_RUNGS * math.log2(max(seconds, 1.0))) / CUT_RUNGS)


#: A job's first search is cut at this factor times its farthest leg's straight-line
#: bound plus :data:`FIRST_CUT_PLUS_S` (never beyond its first limit; a search that falls
#: short runs again in full): as tight as keeps a first search from falling short on the
#: city-scale scenarios, so that the searches scan fewer nodes than at the first limit.
FIRST_CUT_FACTOR = 1.02
#: See :data:`FIRST_CUT_FACTOR`.
FIRST_CUT_PLUS_S = 2.0


def first_cut_s(job: LegJob) -> float:
    """Where the first search of ``job`` is cut (before :func:`cut_rung`): its
    farthest leg's bound recovered from its first limit (made with
    :data:`~mctp.geometry.routes.near_routes.FIRST_LIMIT_FACTOR` and ``_PLUS_S``)."""
    farthest = (job.limit - FIRST_LIMIT_PLUS_S) / FIRST_LIMIT_FACTOR
    return min(FIRST_CUT_FACTOR * farthest + FIRST_CUT_PLUS_S, job.limit)


def alternative_cut(table, job: LegJob, limit: float) -> float:
    """Where the alternative search of ``job`` (searched up to ``limit``) can stop
    (:func:`cut_rung`): just beyond the slowest of its routes that
    :func:`mctp.geometry.routes.routing.best_route` may polish (those over
    :data:`~mctp.geometry.routes.routing.REFINE_ABOVE_BOUND` times the straight-line bound,
    which alone ask for an alternative route; alternative routes are never slower), at
    most ``limit``; 0 when there is none."""
    if job.backwards:
        times = table.search_to(job.terminal, limit)[0][job.others]
        bound = table.line_bound_s[job.others, job.terminal]
    else:
        times = table.search(job.terminal, limit)[0][job.others]
        bound = table.line_bound_s[job.terminal, job.others]
    # the bound a little low: best_route times the chord of the network route itself
    asked = times[times > REFINE_ABOVE_BOUND * bound * (1.0 - 1e-6)]
    if not len(asked):
        return 0.0
    return min(cut_rung(float(asked.max()) * (1.0 + 1e-9) + 1e-9), limit)


#: A scipy Dijkstra call costs about as much as a search scanning this many nodes (it
#: reads every link's weight, whatever it reaches).
CALL_COST_NODES = 2000.0

#: A search cut at ``c`` s scans about this many times ``c ** 2`` nodes (the median over
#: the searches of a city-scale scenario).
NODES_PER_CUT_S2 = 1.2


def call_groups(cuts: list[float], limits: list[float]) -> list[list[int]]:
    """Searches (indices) run in one call each, cut at the farthest of their ``cuts``.

    A call may serve searches whose limits are all at least its cut (each then keeps the
    routes of its own limit, :meth:`mctp.geometry.routes.routing.OnDemandRoutes.search_many`). The
    searches, ordered by cut, are split into runs that minimise the estimated cost:
    :data:`CALL_COST_NODES` per call and :data:`NODES_PER_CUT_S2` times the call's cut
    squared per search.
    """
    order = sorted(range(len(cuts)), key=lambda i: (cuts[i], i))
    best = [0.0] + [math.inf] * len(order)
    start = [0] * (len(order) + 1)
    for end in range(1, len(order) + 1):
        cut, lowest = cuts[order[end - 1]], math.inf
        for first in range(end - 1, -1, -1):  # the run order[first:end]
            lowest = min(lowest, limits[order[first]])
            if cut > lowest:
                break
            cost = best[first] + CALL_COST_NODES + NODES_PER_CUT_S2 * cut * cut * (
                end - first)
            if cost < best[end]:
                best[end], start[end] = cost, first
    groups, end = [], len(order)
    while end > 0:
        groups.append(order[start[end]:end])
        end = start[end]
    return groups[::-1]


def _in_calls(searches: list[tuple[bool, int, float, float]], call) -> None:
    """Run ``searches`` (``(backwards, terminal, limit, cut)``) in few calls per direction,
    backwards first (:func:`call_groups`): ``call(backwards, terminals, limits, cut)``,
    ``cut`` the farthest of the group's."""
    for back in (True, False):
        mine = [search for search in searches if search[0] == back]
        for group in call_groups([m[3] for m in mine], [m[2] for m in mine]):
            call(back, [mine[g][1] for g in group], [mine[g][2] for g in group],
                 max(mine[g][3] for g in group))


def _searching(table, alternative: bool):
    """:func:`_in_calls`' ``call`` that keeps the searches (of the alternative routes
    with ``alternative``) in ``table`` (:meth:`~mctp.geometry.routes.routing.RouteTable.
    search_many` or ``search_many_to``)."""
    def call(back, terminals, limits, cut):
        many = table.search_many_to if back else table.search_many
        many(terminals, limits, alternative=alternative, cut=cut)

    return call


def search_jobs(table, jobs: list[LegJob]) -> list[float]:
    """The searches of a group of jobs, run together: each job's limit rounded up to
    the ladder of :func:`mctp.geometry.routes.near_routes.rung_s` and doubled until its search
    reaches all its legs, searches in one direction run together in a few calls
    (routes, and alternative routes cut at :func:`alternative_cut`). Returns the
    limits.

    A job's first search is cut just beyond its farthest leg (:func:`first_cut_s`, on
    the ladder of :func:`cut_rung`, at most the rounded limit) and kept as the search at
    the rounded limit when it reaches every leg (the same routes,
    :meth:`mctp.geometry.routes.routing.OnDemandRoutes.search_many`); else it runs in full. The
    searches of one call are cut at the farthest of their cuts (at most each one's
    limit, so they keep the same routes), :func:`call_groups`: a scipy Dijkstra call
    costs as much whatever it reaches (it reads every link's weight,
    :data:`CALL_COST_NODES`).
    """
    limits = [float(x) for x in rung_s(np.array([job.limit for job in jobs]))]
    cuts = [min(cut_rung(first_cut_s(job)), limit) for job, limit in zip(jobs, limits,
                                                                        strict=True)]

    def run(indices, alternative=False):
        _in_calls([(jobs[i].backwards, jobs[i].terminal, limits[i], cuts[i])
                   for i in indices if cuts[i] > 0], _searching(table, alternative))

    run(range(len(jobs)))
    pending = []
    for i, job in enumerate(jobs):
        if cuts[i] < limits[i] and not _reached(table, job, limits[i]):
            table.discard(job.terminal, limits[i], job.backwards)  # short: run it in full
            pending.append(i)
    cuts = list(limits)
    while pending:
        run(pending)
        left = []
        for i in pending:
            if not (_reached(table, jobs[i], limits[i]) or math.isinf(limits[i])):
                limits[i] = 2.0 * limits[i] if limits[i] < 1e7 else math.inf
                cuts[i] = limits[i]
                left.append(i)
        pending = left
    if table.line_bound_s is not None:
        cuts = [alternative_cut(table, job, limit) for job, limit in zip(jobs, limits,
                                                                         strict=True)]
    run(range(len(jobs)), alternative=True)
    return limits


def probe_pairs(table, pairs: list[tuple[int, int]]) -> None:
    """Run the searches that the routes of ``pairs`` (legs built on demand) need, in few
    calls, before their legs are built
    (:meth:`mctp.geometry.legs.flight_data.FlightData.build_missing`).

    Each leg's route comes from a search from its source (backwards: into its target)
    at a limit of a ladder that starts at the terminal's own limit
    (:meth:`~mctp.geometry.routes.routing.OnDemandRoutes.search_limit`): one search may fall short
    and the next run further, and a far limit scans far more than the route needs.
    Here each terminal gets one *probe* (:meth:`~mctp.geometry.routes.routing.OnDemandRoutes.probe`)
    cut just beyond its legs (:func:`first_cut_s`'s margin on their straight-line
    bounds, on the ladder of :func:`cut_rung`, at most where the ladder starts), which
    tells every leg it reaches its route and limit without another search; the probes
    of one direction run in a few calls (:func:`call_groups`). Then the alternative
    searches that the legs within their terminal's limit ask for run the same way, each
    cut just beyond its routes (:func:`probe_alternatives`). The routes, their limits
    and so the legs are the same as without the probes; a leg a probe falls short of
    runs the ladder's own searches.
    """
    if table.line_bound_s is None or table.source_limit_s is None:
        return
    cuts: dict = {}  # (backwards, terminal) -> the farthest cut its legs ask for
    for k, j in pairs:
        back = table.backwards(j)
        terminal, node = (j, k) if back else (k, j)
        if table.probed(terminal, node, back)[0] is not None:
            continue
        own = float((table.target_limit_s if back else table.source_limit_s)[terminal])
        bound = float(table.line_bound_s[k, j])
        if not math.isfinite(bound):
            continue
        cut = min(cut_rung(FIRST_CUT_FACTOR * bound + FIRST_CUT_PLUS_S),
                  table.ladder_start(k, j, own))
        cuts[back, terminal] = max(cuts.get((back, terminal), 0.0), cut)
    _in_calls([(back, terminal, math.inf, cut) for (back, terminal), cut in cuts.items()],
              lambda back, terminals, _, cut: table.probe(terminals, cut, back))
    probe_alternatives(table, pairs)


def probe_alternatives(table, pairs: list[tuple[int, int]]) -> None:
    """The alternative searches that :func:`mctp.geometry.routes.routing.flown_route` asks for
    the legs ``pairs`` (those within their terminal's own limit and slower than
    :data:`~mctp.geometry.routes.routing.REFINE_ABOVE_BOUND` times their straight-line bound),
    run in few calls, each terminal's cut just beyond its slowest such route and kept as
    the search at its limit (:meth:`~mctp.geometry.routes.routing.OnDemandRoutes.search_many`)."""
    asked: dict = {}  # (backwards, terminal, limit) -> cut
    for k, j in pairs:
        if not table.within_source_limit(k, j):
            continue
        t = table.time(k, j)
        if not (math.isfinite(t) and t > REFINE_ABOVE_BOUND * float(table.line_bound_s[k, j])
                * (1.0 - 1e-6)):
            continue
        back = table.backwards(j)
        terminal = j if back else k
        limit = table.target_search_limit(k, j) if back else table.search_limit(k, j)
        key = (back, terminal, float(limit))
        asked[key] = max(asked.get(key, 0.0), min(cut_rung(t * (1.0 + 1e-9) + 1e-9), limit))
    _in_calls([(*key, cut) for key, cut in asked.items()], _searching(table, True))


def build_jobs(builder, jobs: list[LegJob]) -> list:
    """:func:`build_job` for a group of jobs, their searches run together first
    (:func:`search_jobs`)."""
    limits = search_jobs(builder.routes, jobs)
    return [build_job(builder, job, limit) for job, limit in zip(jobs, limits, strict=True)]


class SharedSamples:
    """Room for legs' samples in memory shared with forked workers.

    A worker puts each job's samples here (:meth:`put`) and sends back only where they
    lie, so tens of megabytes of samples are not pickled through the pool's pipes;
    :meth:`get` reads them back. When the room is full, :meth:`put` declines and the
    samples travel the usual way.

    Parameters
    ----------
    capacity
        Samples the room holds (address space only: untouched pages cost nothing).
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = max(int(capacity), 1)
        self._buffers = (mmap.mmap(-1, 8 * self.capacity), mmap.mmap(-1, 24 * self.capacity))
        self.t_s = np.frombuffer(self._buffers[0], dtype=np.float64)
        self.xyz_m = np.frombuffer(self._buffers[1], dtype=np.float64).reshape(-1, 3)
        self._used = mp.get_context("fork").Value("q", 0)

    def put(self, t_s: np.ndarray, xyz_m: np.ndarray) -> int | None:
        """Store samples; their first row, or ``None`` when they do not fit."""
        n = len(t_s)
        with self._used.get_lock():
            start = self._used.value
            if start + n > self.capacity:
                return None
            self._used.value = start + n
        self.t_s[start:start + n] = t_s
        self.xyz_m[start:start + n] = xyz_m
        return start

    def get(self, start: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``n`` samples stored from row ``start`` (views)."""
        return self.t_s[start:start + n], self.xyz_m[start:start + n]


#: :class:`SharedSamples` room per leg to build (over twice the samples a city-scale leg
#: averages).
SHARED_SAMPLES_PER_LEG = 512

_WORKER_SHARED: SharedSamples | None = None


def _build_jobs(jobs: list) -> list:
    out = build_jobs(_WORKER_BUILDER, jobs)
    if _WORKER_SHARED is None:
        return out
    for r, result in enumerate(out):
        start = _WORKER_SHARED.put(result[2], result[3])
        if start is not None:  # the samples stay here: send where they are
            out[r] = (result[0], result[1], start, None, *result[4:])
    return out


def _build_pairs(groups: list) -> list:
    out = []
    for k, targets in groups:
        for j in targets:
            xyz, leg = _WORKER_BUILDER(int(k), int(j))
            out.append((xyz, leg.t_s, leg.xyz_m))
    return out


def _on_pool(builder, work, items: list, workers: int, progress: bool, label: str) -> list:
    """``work(chunk)`` for every chunk of ``items``, on ``workers`` forked processes (or
    here), the results concatenated in order."""
    global _WORKER_BUILDER
    out: list = []
    _WORKER_BUILDER = builder
    try:
        if workers > 1 and len(items) > 1 and fork_pool_allowed():
            with mp.get_context("fork").Pool(workers) as pool, while_workers_run():
                for part in progress_steps(pool.imap(work, items), label, enabled=progress,
                                           total=len(items)):
                    out += part
        else:
            for item in progress_steps(items, label, enabled=progress):
                out += work(item)
    finally:
        _WORKER_BUILDER = None
    return out


def build_by_job(builder, jobs: list[LegJob], workers: int | None = None,
                 progress: bool = False, chunk: int = 16) -> list:
    """:func:`build_job` for every job, on ``workers`` forked processes.

    Jobs are handed out ``chunk`` at a time, widest searches first and jobs with one
    search limit together (one call searches them all). Each job's legs are built the
    same way wherever and with whichever others they are built, so the answer does not
    depend on ``workers``; the limits found are written into the builder's route table
    here too. Returns the results in job order.
    """
    n_legs = sum(len(job.others) for job in jobs)
    if workers is None:
        workers = min(os.cpu_count() or 1, 2) if n_legs >= PARALLEL_ABOVE_LEGS else 1
    rungs = rung_s(np.array([job.limit for job in jobs])) if jobs else np.zeros(0)
    order = sorted(range(len(jobs)), key=lambda i: (-rungs[i], not jobs[i].backwards, i))
    first: dict = {}
    if workers > 1 and len(order) > 2 * chunk and fork_pool_allowed():
        # one small job here first: numba's kernels are loaded (or compiled) once, in
        # this process, and the forked workers inherit them (and the link matrices)
        # instead of each loading its own
        builder.routes.prepare()
        i = order.pop()
        first[i] = build_jobs(builder, [jobs[i]])[0]
    groups = [order[lo:lo + chunk] for lo in range(0, len(order), chunk)]
    global _WORKER_SHARED
    if first:  # on forked workers: their samples come back through shared memory
        _WORKER_SHARED = SharedSamples(SHARED_SAMPLES_PER_LEG * n_legs)
    try:
        done = _on_pool(builder, _build_jobs, [[jobs[i] for i in g] for g in groups],
                        workers, progress, "building leg trajectories")
        shared = _WORKER_SHARED
    finally:
        _WORKER_SHARED = None
    done = [(r[0], r[1], *shared.get(r[2], int(r[1].sum())), *r[4:]) if r[3] is None
            else r for r in done]
    found = dict(zip([i for g in groups for i in g], done, strict=True)) | first
    out = [found[i] for i in range(len(jobs))]
    table = builder.routes
    for job, result in zip(jobs, out, strict=True):
        (table.target_limit_s if job.backwards else table.source_limit_s)[job.terminal] = \
            result[0]
    return out


def build_pairs(builder, pairs: list[tuple[int, int]], workers: int) -> list:
    """The legs ``pairs`` as ``(route polyline, t_s, xyz_m)``, in the order given, built
    grouped by source on ``workers`` forked processes (the route table's limits are
    left as they are, so the answer does not depend on ``workers``)."""
    by_source: dict[int, list[int]] = {}
    for k, j in pairs:
        by_source.setdefault(int(k), []).append(int(j))
    groups = list(by_source.items())
    per = max(1, len(groups) // (4 * max(workers, 1)))
    chunks = [groups[lo:lo + per] for lo in range(0, len(groups), per)]
    built = _on_pool(builder, _build_pairs, chunks, workers, False, "building legs")
    order = [(k, j) for k, targets in groups for j in targets]
    found = dict(zip(order, built, strict=True))
    return [found[(int(k), int(j))] for k, j in pairs]
