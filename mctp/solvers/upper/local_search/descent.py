"""The descent, the iterated local search and the GA's entry point.

:func:`improve_routes` is the descent, :func:`iterated_local_search` repeats
perturbation (:mod:`.perturb`) and descent, :func:`fleet_local_search` does the same
with each flying drone priced and the fleet size free within bounds, and
:func:`improve_chromosome` is the GA's memetic step: it scores with the decoder before
and after (re-running the search while the decoder's new end stations keep improving
it) and keeps the change only when the decoded F does not get worse.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mctp.solvers.upper.decoder import decode_one
from mctp.solvers.upper.local_search.marks import new_marks, no_marks, stamp
from mctp.solvers.upper.local_search.neighbours import Neighbours, all_neighbours, all_stations
from mctp.solvers.upper.local_search.or_opt import or_opt_pass
from mctp.solvers.upper.local_search.perturb import new_rng, perturb
from mctp.solvers.upper.local_search.state import (
    FleetRules,
    Legs,
    Pricing,
    RouteState,
    Weights,
    copy_routes,
    flying,
    full_objective,
    load,
    new_scratch,
    new_state,
    objective,
    store,
    update_all,
)
from mctp.solvers.upper.local_search.swap import swap_pass
from mctp.solvers.upper.local_search.two_opt import two_opt_pass
from mctp.solvers.upper.local_search.two_opt_star import two_opt_star_granular, two_opt_star_pass

#: The iterated local search accepts a trial within this fraction above the best so far.
ACCEPT_SLACK = 0.005

#: Above this many tasks the GA's search is granular everywhere: 2-opt* on neighbour
#: edges and the don't-look marks; below, the full 2-opt* pass (every cut pair, O(n^2))
#: is cheap enough.
GRANULAR_TASKS = 100

#: Move budget of a search run to its local optimum.
_UNBOUNDED = np.int64(1 << 40)


@njit(cache=True)
def descend(state, legs, pricing, rules, near, scratch, marks, max_moves):
    """Apply the neighbourhoods in turn until none improves or ``max_moves`` are made.

    With ``rules.granular`` and no idle drone allowed tasks, 2-opt* is the granular one.
    Idle drones get tasks (Or-opt and 2-opt*, the latter as if drones were free) when
    ``rules.allow_new``. Returns the moves applied.
    """
    m = legs.m
    moves = 0
    granular = rules.granular and not rules.allow_new
    while moves < max_moves:
        before = moves
        moves += two_opt_pass(state, legs, pricing, max_moves - moves, marks)
        moves += or_opt_pass(state, legs, pricing, rules, near, scratch, marks,
                             max_moves - moves)
        fly = flying(state.n_tasks, m)
        if fly >= 2:
            moves += swap_pass(state, legs, pricing, max_moves - moves, near.tasks, scratch,
                               marks)
        if granular:
            if fly >= 2:
                moves += two_opt_star_granular(state, legs, pricing, max_moves - moves,
                                               near.tasks, scratch, marks)
        elif fly >= 2 or (rules.allow_new and fly < m):
            moves += two_opt_star_pass(state, legs, pricing, max_moves - moves,
                                       rules.allow_new, scratch, marks)
        if moves == before:
            break
    return moves


@njit(cache=True)
def _scratch_for(m, n, near):
    """Work arrays for a search on the neighbourhoods ``near``."""
    return new_scratch(m, n, m + 2 * near.tasks.shape[1])


@njit(cache=True)
def improve_routes(order, alloc, legs, fixed_end, per_distance, per_time, closed, max_moves,
                   allow_new):
    """Improve the routes of a chromosome by local search; in place; return the objective.

    Parameters
    ----------
    order, alloc
        The chromosome (int64, length n), overwritten with the improved routes: each
        drone's tasks in route order, drones in increasing index, ``alloc`` the drone.
    legs
        The leg times, distances and task work (:class:`~.state.Legs`).
    fixed_end
        ``(m,)`` end station of each drone (int64); ignored when ``closed``.
    per_distance, per_time
        Weights of the total distance and of the longest route time.
    closed
        Every drone returns to its own start station.
    max_moves
        Most improving moves to apply.
    allow_new
        Let idle drones receive tasks (the fleet can then grow; it never shrinks).

    Returns
    -------
    float
        The local objective of the improved routes (never more than before).
    """
    m, n = legs.m, order.shape[0]
    state = new_state(m, n)
    load(order, alloc, m, fixed_end, closed, state.stops, state.n_tasks)
    update_all(state, legs)
    tol = 1e-11 * (1.0 + abs(objective(state.totals, m, per_distance, per_time)))
    pricing = Pricing(per_distance, per_time, 0.0, tol)
    fly = flying(state.n_tasks, m)
    rules = FleetRules(fly, m if allow_new else fly, allow_new, np.bool_(False),
                       np.bool_(False))
    near = Neighbours(all_neighbours(m, n), all_stations(m, n))
    descend(state, legs, pricing, rules, near, _scratch_for(m, n, near), no_marks(), max_moves)
    store(state.stops, state.n_tasks, m, order, alloc)
    update_all(state, legs)
    return objective(state.totals, m, per_distance, per_time)


@njit(cache=True)
def iterated_local_search(order, alloc, legs, fixed_end, per_distance, per_time, closed,
                          iterations, seed, allow_new):
    """Descent, then ``iterations`` rounds of perturbation and descent; keep the best.

    A perturbation is a double bridge inside a route (segments of at most 30 tasks) or,
    with several drones flying, two random segment relocations between routes. A trial
    replaces the current routes when it is no worse than them or within
    :data:`ACCEPT_SLACK` of the best so far. The best routes are written back into the
    chromosome as in :func:`improve_routes`.

    Parameters
    ----------
    order, alloc, legs, fixed_end, per_distance, per_time, closed, allow_new
        As in :func:`improve_routes`.
    iterations
        Perturbation rounds (0: a plain descent).
    seed
        Seed of the perturbations' own generator; the same seed gives the same result.

    Returns
    -------
    float
        The local objective of the best routes (never more than before).
    """
    m, n = legs.m, order.shape[0]
    state = new_state(m, n)
    load(order, alloc, m, fixed_end, closed, state.stops, state.n_tasks)
    fly = flying(state.n_tasks, m)
    rules = FleetRules(fly, m if allow_new else fly, allow_new, np.bool_(False),
                       np.bool_(False))
    return fleet_local_search(order, alloc, legs, fixed_end, closed,
                              Weights(per_distance, per_time, 0.0), rules,
                              Neighbours(all_neighbours(m, n), all_stations(m, n)),
                              iterations, seed)


@njit(cache=True)
def _restore(state, saved_stops, saved_n_tasks, marks, clock):
    """Back to the saved routes after a rejected trial; the routes the trial changed are
    marked changed again."""
    copy_routes(saved_stops, saved_n_tasks, state.stops, state.n_tasks)
    for d in range(state.n_tasks.shape[0] if marks.shape[0] > 0 else 0):
        if marks[2 + d] > clock:
            stamp(marks, d)


@njit(cache=True)
def _iterate(state, legs, weights, pricing, rules, near, scratch, marks, iterations, seed):
    """The perturbation rounds of :func:`fleet_local_search` from the local optimum in
    ``state``; the best routes (``state``'s own arrays when there are no rounds)."""
    m = legs.m
    rng = new_rng(seed)
    cur = full_objective(state, m, weights)
    best = cur
    best_R, best_K = state.stops, state.n_tasks  # copies only when there are rounds
    cur_R, cur_K = state.stops, state.n_tasks
    if iterations > 0:
        cur_R = np.empty_like(state.stops)
        cur_K = np.empty_like(state.n_tasks)
        best_R = np.empty_like(state.stops)
        best_K = np.empty_like(state.n_tasks)
        copy_routes(state.stops, state.n_tasks, cur_R, cur_K)
        copy_routes(state.stops, state.n_tasks, best_R, best_K)
    tol = pricing.tol
    for _ in range(iterations):
        clock = marks[0] if marks.shape[0] > 0 else 0
        perturb(state, m, rules.allow_new and flying(state.n_tasks, m) < rules.hi,
                scratch.buf1, rng, marks)
        update_all(state, legs)
        descend(state, legs, pricing, rules, near, scratch, marks, _UNBOUNDED)
        f = full_objective(state, m, weights)
        if f <= cur + tol or f < best * (1.0 + ACCEPT_SLACK):
            cur = f
            copy_routes(state.stops, state.n_tasks, cur_R, cur_K)
            if f < best - tol:
                best = f
                copy_routes(state.stops, state.n_tasks, best_R, best_K)
        else:
            _restore(state, cur_R, cur_K, marks, clock)
    return best_R, best_K


@njit(cache=True)
def fleet_local_search(order, alloc, legs, fixed_end, closed, weights, rules, near, iterations,
                       seed):
    """:func:`iterated_local_search` with the fleet size in the objective.

    Each flying drone costs ``weights.per_drone``; ``rules`` (:class:`~.state.FleetRules`)
    say how many drones may fly and which moves may change that: with ``fleet_moves``
    Or-opt may empty a route or give an idle drone tasks; ``allow_new`` lets 2-opt* and
    the perturbations give idle drones tasks too (2-opt* then ignores the drone's price;
    the descent's other moves and the acceptance test count it); ``granular``: 2-opt* on
    neighbour edges and the don't-look marks. ``near``: the granular neighbourhoods
    (:class:`~.neighbours.Neighbours`). Returns the objective with the drones' price.
    """
    m, n = legs.m, order.shape[0]
    state = new_state(m, n)
    load(order, alloc, m, fixed_end, closed, state.stops, state.n_tasks)
    update_all(state, legs)
    tol = 1e-11 * (1.0 + abs(full_objective(state, m, weights)))
    pricing = Pricing(weights.per_distance, weights.per_time, weights.per_drone, tol)
    scratch = _scratch_for(m, n, near)
    marks = new_marks(m, legs.dist.shape[0]) if rules.granular and not rules.allow_new else \
        no_marks()
    descend(state, legs, pricing, rules, near, scratch, marks, _UNBOUNDED)
    best_R, best_K = _iterate(state, legs, weights, pricing, rules, near, scratch, marks,
                              iterations, seed)
    store(best_R, best_K, m, order, alloc)
    best = RouteState(best_R, best_K, state.prefix, state.work_to, state.totals)
    update_all(best, legs)
    return full_objective(best, m, weights)


@njit(cache=True, nogil=True)
def improve_chromosome(order, alloc, problem, iterations, seed, near, granular):
    """The GA's memetic step: descent or ILS on one chromosome; return its decoded F.

    The end stations are the decoder's for the chromosome as given, kept fixed during the
    search; the local objective weighs distance by ``q[1] / scales[1]``, the longest
    route time by ``q[2] / scales[2]`` and a flying drone by ``q[0] / scales[0]``. The
    chromosome changes, in place, only when its decoded F (recharge stops and end
    assignment included) does not get worse.

    Parameters
    ----------
    order, alloc
        The chromosome (int64), improved in place.
    problem
        The decoder's arrays (:class:`~mctp.solvers.upper.decoder.ProblemArrays`).
    iterations
        0 for a plain descent, else the perturbation rounds of the iterated search.
    seed
        Seed of the perturbations.
    near
        The granular neighbourhoods (:class:`~.neighbours.Neighbours`).
    granular
        Granular 2-opt* and don't-look marks (the GA: above :data:`GRANULAR_TASKS`).

    Returns
    -------
    float
        The decoded F of the chromosome on return.
    """
    q, scales = problem.q, problem.scales
    f0, _, _, ends = decode_one(order, alloc, problem)
    new_order = order.copy()
    new_alloc = alloc.copy()
    weights = Weights(q[1] / scales[1], q[2] / scales[2], q[0] / scales[0])
    rules = FleetRules(np.int64(problem.min_uavs), np.int64(problem.max_uavs), np.bool_(False),
                       np.bool_(True), granular)
    legs = Legs(problem.time, problem.dist, problem.work, problem.m)
    best = f0
    for rnd in range(3):
        # the end stations follow the routes: search, re-decode (ends re-assigned), again
        fleet_local_search(new_order, new_alloc, legs, ends, problem.closed, weights,
                           rules, near, iterations if rnd == 0 else 0, seed + rnd)
        f1, _, _, ends = decode_one(new_order, new_alloc, problem)
        if not f1 < best - 1e-12 * (1.0 + abs(best)):
            if f1 <= best:
                best = f1
                order[:] = new_order
                alloc[:] = new_alloc
            break
        best = f1
        order[:] = new_order
        alloc[:] = new_alloc
    return best
