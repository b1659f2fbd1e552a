"""Delay robustness: Monte Carlo over timing errors of a timed plan.

Real drones are never on time. This module perturbs every drone's timeline of a plan
(:class:`~mctp.plans.schedule.Schedule`: its own trajectories, hovering included) with
random timing errors bounded by ``D`` seconds and counts the samples in which two drones
lose separation, under the scenario's one conflict rule (sphere or cylinder of
:class:`~mctp.scenario.definition.ConflictRules`, as :func:`~mctp.domain.types.within` tests it,
tangential contact included; the temporal buffer is a planning margin and plays no part
here), or two drones are on one station at once.

Error models (each a monotone time warp of a drone's planned timeline; the drone flies
its planned path, only later or earlier):

* ``shift``: the whole timeline shifted by one error uniform in ``[-D, D]`` per drone
  (a late or early take-off, a clock offset). Two drones' relative error is then at most
  ``2 D``, so a plan made with ``time_buffer_s >= 2 D`` never loses separation.
* ``legs``: every take-off wait, leg and stay (work plus hold) of a drone is late by an
  independent delay uniform in ``[0, 2 D / n]``, ``n`` the drone's number of them (a slow
  leg, a hold overrun); the delays accumulate along the timeline (on average ``D`` by the
  end) and the accumulated delay is capped at ``D``. Drones drift apart gradually.

How a sample is checked (vectorised with numpy): the planned timelines are cut into
windows of :data:`WINDOW_S`; for each pair of drones only the windows whose positions,
over every planned time a perturbation within ``D`` can bring there, come within
:data:`SCREEN_FACTOR` times the separation are sampled, every ``dt_s`` (0.1 s) of actual
time. The closest approach of a sample is the least distance between two airborne
drones among those samples; a sample whose drones all stay farther apart than the
screen counts as the screen's radius (its distribution is cut there).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from mctp.domain.types import within
from mctp.errors import InputError

#: Error models of :func:`delay_robustness`.
DELAY_MODELS = ("shift", "legs")

#: Time window (s) of the broad phase.
WINDOW_S = 2.0

#: Pairs farther apart than this many separations are not sampled.
SCREEN_FACTOR = 2.0

#: (sample, row) positions evaluated at once (bounds the memory).
CHUNK_ELEMENTS = 2_000_000


@dataclass(frozen=True)
class RobustnessReport:
    """Outcome of :func:`delay_robustness`.

    Parameters
    ----------
    delay_s, model, seed
        The error bound ``D``, the error model and the seed.
    lost
        ``(samples,)`` bool: whether each sample lost separation (or put two drones on
        one station at once).
    min_distance_m
        ``(samples,)`` closest approach between two airborne drones in each sample,
        cut at ``screen_m``.
    screen_m
        The screen's radius (``SCREEN_FACTOR`` times the separation).
    pair_losses
        ``{(uav_a, uav_b): samples}`` in which the pair lost separation.
    """

    delay_s: float
    model: str
    seed: int
    lost: np.ndarray
    min_distance_m: np.ndarray
    screen_m: float
    pair_losses: dict = field(default_factory=dict)

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.lost.size)

    @property
    def losses(self) -> int:
        """Samples with a loss of separation."""
        return int(self.lost.sum())

    @property
    def loss_rate(self) -> float:
        """Share of the samples with a loss of separation."""
        return self.losses / self.samples if self.samples else 0.0

    def to_json(self) -> dict:
        """``{"samples", "losses", "loss_rate", "min_distance_m": {"min", "p5", "median"}}``."""
        d = self.min_distance_m
        return {"samples": self.samples, "losses": self.losses,
                "loss_rate": round(self.loss_rate, 6),
                "min_distance_m": {"min": round(float(d.min()), 3),
                                   "p5": round(float(np.percentile(d, 5)), 3),
                                   "median": round(float(np.median(d)), 3)}}


@dataclass(frozen=True)
class _Drone:
    """A drone's planned timeline: trajectory, airborne intervals, stays and knots."""

    id: str
    trajectory: object
    airborne: np.ndarray  # (k, 2) take-off to station landing
    stays: tuple  # (station, arrive, depart) planned
    knots: np.ndarray  # event times: take-off waits, legs and stays start and end here


def _drone(uav) -> _Drone:
    airborne, stays, knots, start = [], [], [0.0], None
    for k, v in enumerate(uav.visits):
        knots.append(v.arrive_s)
        if v.depart_s is not None:
            knots.append(v.depart_s)
        if v.kind == "station":
            if start is not None:
                airborne.append((start, v.arrive_s))
            start = v.depart_s
            stays.append((v.node, -math.inf if k == 0 else v.arrive_s,
                          math.inf if v.depart_s is None else v.depart_s))
    return _Drone(uav.id, uav.trajectory, np.array(airborne, dtype=float).reshape(-1, 2),
                  tuple(stays), np.unique(np.array(knots, dtype=float)))


def _airborne_at(drone: _Drone, tau: np.ndarray) -> np.ndarray:
    """Whether the drone is airborne at planned times ``tau`` (any shape)."""
    edges = drone.airborne.ravel()
    return np.searchsorted(edges, tau, side="right") % 2 == 1


def _warps(drones: list[_Drone], model: str, delay_s: float, samples: int,
           rng: np.random.Generator) -> list:
    """Per drone the perturbation of each sample: ``(samples,)`` shifts (``shift``) or
    ``(samples, knots)`` accumulated delays at its knots (``legs``)."""
    if model == "shift":
        return [rng.uniform(-delay_s, delay_s, samples) for _ in drones]
    out = []
    for drone in drones:
        n = len(drone.knots)  # the delay at knot k covers the k periods before it
        steps = rng.uniform(0.0, 2.0 * delay_s / max(n - 1, 1), (samples, n))
        steps[:, 0] = 0.0
        out.append(np.minimum(np.cumsum(steps, axis=1), delay_s))
    return out


def _planned_times(drone: _Drone, warp: np.ndarray, t: np.ndarray, model: str
                   ) -> np.ndarray:
    """Planned times ``(s, n)`` at which the drone is at actual times ``t`` ``(n,)``."""
    if model == "shift":
        return t[None, :] - warp[:, None]
    out = np.empty((warp.shape[0], t.size))
    for s in range(warp.shape[0]):
        out[s] = _inverse_warp(t, drone.knots + warp[s], drone.knots, warp[s])
    return out


def _inverse_warp(t: np.ndarray, actual: np.ndarray, planned: np.ndarray,
                  delay: np.ndarray) -> np.ndarray:
    """The planned time of each actual time ``t`` under knots ``planned -> actual``;
    outside the knots the first or last delay holds."""
    tau = np.interp(t, actual, planned)
    tau = np.where(t < actual[0], t - delay[0], tau)
    return np.where(t > actual[-1], t - delay[-1], tau)


def _candidate_rows(drones: list[_Drone], rules, delay_s: float, dt_s: float,
                    screen_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``(i, j, t)``: drone pairs and actual times worth sampling."""
    ends = [d.airborne[:, 1].max() for d in drones if len(d.airborne)]
    if len(drones) < 2 or not ends:
        return (np.zeros(0, dtype=np.int64),) * 2 + (np.zeros(0),)
    per = max(1, int(round(WINDOW_S / dt_s)))
    t0 = -delay_s
    n_win = int(math.ceil((max(ends) + 2 * delay_s) / (per * dt_s))) + 1
    grid = t0 + dt_s * np.arange(n_win * per)
    reach = int(math.ceil(delay_s / (per * dt_s)))
    lo = np.full((len(drones), n_win, 3), np.nan)
    hi = np.full((len(drones), n_win, 3), np.nan)
    for u, drone in enumerate(drones):
        pos = drone.trajectory.position_at(grid)
        pos[~_airborne_at(drone, grid)] = np.nan
        blocks = pos.reshape(n_win, per, 3)
        with warnings.catch_warnings():  # windows with no airborne sample are all NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            b_lo, b_hi = np.nanmin(blocks, axis=1), np.nanmax(blocks, axis=1)
        grown_lo, grown_hi = b_lo.copy(), b_hi.copy()
        for k in range(1, reach + 1):  # planned times a perturbation within D reaches
            grown_lo[k:] = np.fmin(grown_lo[k:], b_lo[:-k])
            grown_lo[:-k] = np.fmin(grown_lo[:-k], b_lo[k:])
            grown_hi[k:] = np.fmax(grown_hi[k:], b_hi[:-k])
            grown_hi[:-k] = np.fmax(grown_hi[:-k], b_hi[k:])
        lo[u], hi[u] = grown_lo, grown_hi
    i, j = np.triu_indices(len(drones), 1)
    near = ((lo[i] <= hi[j] + screen_m) & (lo[j] <= hi[i] + screen_m)).all(axis=2)
    pair, window = np.nonzero(near)
    offsets = np.arange(per)
    times = grid[(window[:, None] * per + offsets[None, :]).ravel()]
    return np.repeat(i[pair], per), np.repeat(j[pair], per), times


def delay_robustness(scenario, schedule, delay_s: float, model: str = "shift",
                     samples: int = 1000, seed: int = 0, dt_s: float = 0.1
                     ) -> RobustnessReport:
    """Monte Carlo of timing errors within ``delay_s`` on ``schedule``; see the module notes.

    Parameters
    ----------
    scenario
        The plan's :class:`~mctp.scenario.definition.Scenario` (its conflict rules).
    schedule
        The timed plan.
    delay_s
        The error bound ``D`` (s), >= 0.
    model
        ``shift`` or ``legs``.
    samples
        Number of Monte Carlo samples, >= 1.
    seed
        Seed of the random errors.
    dt_s
        Sampling step (s) of actual time.

    Raises
    ------
    InputError
        On a bad model, delay, sample count or step.
    """
    if model not in DELAY_MODELS:
        raise InputError(f"robustness: --model must be one of {', '.join(DELAY_MODELS)}, "
                         f"got '{model}'")
    if not (math.isfinite(delay_s) and delay_s >= 0):
        raise InputError(f"robustness: --delay-s must be a finite number >= 0, got {delay_s}")
    if not (isinstance(samples, int) and samples >= 1):
        raise InputError(f"robustness: --samples must be an integer >= 1, got {samples}")
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise InputError(f"robustness: dt_s must be a finite number > 0, got {dt_s}")
    rules = scenario.conflicts
    screen = SCREEN_FACTOR * max(rules.separation_m, rules.vertical_separation_m
                                 if rules.shape == "cylinder" else 0.0)
    drones = [_drone(u) for u in schedule.uavs]
    rng = np.random.default_rng(seed)
    warps = _warps(drones, model, float(delay_s), samples, rng)
    lost = np.zeros(samples, dtype=bool)
    closest = np.full(samples, screen)
    pair_lost: dict[tuple[int, int], np.ndarray] = {}
    rows_i, rows_j, times = _candidate_rows(drones, rules, float(delay_s), dt_s, screen)
    if times.size:
        chunk = max(1, CHUNK_ELEMENTS // times.size)
        involved = np.unique(np.r_[rows_i, rows_j])
        for first in range(0, samples, chunk):
            block = slice(first, min(first + chunk, samples))
            pos, on = {}, {}
            for u in involved.tolist():
                tau = _planned_times(drones[u], warps[u][block], times, model)
                pos[u] = drones[u].trajectory.position_at(tau)
                on[u] = _airborne_at(drones[u], tau)
            # gather each row's two drones (rows are grouped by pair)
            n = block.stop - block.start
            delta = np.empty((n, times.size, 3))
            both = np.empty((n, times.size), dtype=bool)
            starts = np.flatnonzero(np.r_[True, (rows_i[1:] != rows_i[:-1])
                                          | (rows_j[1:] != rows_j[:-1])])
            stops = np.r_[starts[1:], times.size]
            for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
                i, j = int(rows_i[a]), int(rows_j[a])
                delta[:, a:b] = pos[i][:, a:b] - pos[j][:, a:b]
                both[:, a:b] = on[i][:, a:b] & on[j][:, a:b]
            dist = np.where(both, np.linalg.norm(delta, axis=2), np.inf)
            close = both & within(delta, rules)
            closest[block] = np.minimum(closest[block], dist.min(axis=1, initial=np.inf))
            lost[block] |= close.any(axis=1)
            for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
                hit = close[:, a:b].any(axis=1)
                if hit.any():
                    key = (int(rows_i[a]), int(rows_j[a]))
                    mark = pair_lost.setdefault(key, np.zeros(samples, dtype=bool))
                    mark[block] |= hit
    _station_losses(drones, warps, model, lost, pair_lost, samples)
    pairs = {(drones[i].id, drones[j].id): int(mask.sum())
             for (i, j), mask in sorted(pair_lost.items()) if mask.any()}
    return RobustnessReport(float(delay_s), model, int(seed), lost, closest, screen, pairs)


def _station_losses(drones: list[_Drone], warps: list, model: str, lost: np.ndarray,
                    pair_lost: dict, samples: int) -> None:
    """Mark the samples in which two drones are on one station at once."""
    by_station: dict[str, list[tuple[int, float, float]]] = {}
    for u, drone in enumerate(drones):
        for node, arrive, depart in drone.stays:
            by_station.setdefault(node, []).append((u, arrive, depart))

    def actual(u: int, planned: float) -> np.ndarray:
        if not math.isfinite(planned):
            return np.full(samples, planned)
        if model == "shift":
            return planned + warps[u]
        knots = drones[u].knots
        return planned + np.array([np.interp(planned, knots, w) for w in warps[u]])

    for uses in by_station.values():
        for x, (u, a0, a1) in enumerate(uses):
            for v, b0, b1 in uses[x + 1:]:
                if u == v:
                    continue
                start = np.maximum(actual(u, a0), actual(v, b0))
                end = np.minimum(actual(u, a1), actual(v, b1))
                hit = end > start + 1e-9
                if hit.any():
                    lost |= hit
                    key = (min(u, v), max(u, v))
                    mark = pair_lost.setdefault(key, np.zeros(samples, dtype=bool))
                    mark |= hit


def load_plan_inputs(scenario_path: str, plan_path: str, force: bool = False):
    """The scenario and the plan made for it, checked to belong together.

    The one place where the robustness command and figure read their inputs: the plan's
    scenario fingerprint must match (:func:`mctp.plans.plan_binding.load_plan_for`;
    ``force`` checks a plan made for another scenario anyway), and every node it visits
    must be one of the scenario's.
    """
    from mctp.plans.plan_binding import check_plan_nodes, load_plan_for
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(scenario_path)
    schedule = load_plan_for(scenario, plan_path, force)
    check_plan_nodes(scenario, schedule, plan_path, scenario_path)
    return scenario, schedule
