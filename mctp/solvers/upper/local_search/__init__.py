"""Numba local search over the routes a GA chromosome encodes (the GA's memetic step).

A chromosome (:mod:`mctp.solvers.upper.decoder`) is ``order`` (a permutation of the tasks
``0..n-1``) and ``alloc`` (the drone, i.e. station index, serving the task at each
position); a drone serves its tasks in sequence order. Here each drone's route is

    start station ``d`` -> its tasks in order -> end station,

the end station being ``d`` itself when ``closed`` and ``fixed_end[d]`` otherwise (kept
fixed). A route's distance is the sum of its legs, its time the sum of its leg times plus
the work of its tasks; a drone without tasks does not fly and counts zero. The local
objective is

    q2/D * (sum of route distances) + q3/T * (max over drones of route time),

endurance and recharge stops being ignored (the decoder inserts those afterwards).

The modules, one move family each, over a named route state (:mod:`.state`):

- :mod:`.two_opt`: reverse a segment inside a route;
- :mod:`.or_opt`: move a segment of 1-3 tasks, optionally reversed, to another place of
  the same or another route (granular: next to one of its first task's neighbours, or
  first in the route of one of its nearest stations);
- :mod:`.swap`: exchange two single tasks of two routes, the partner a neighbour;
- :mod:`.two_opt_star`: cut two routes and reconnect them, on every cut pair or on
  neighbour edges only;
- :mod:`.perturb`: the iterated search's random kicks; :mod:`.marks`: don't-look marks;
  :mod:`.neighbours`: the granular neighbour lists;
- :mod:`.descent`: the descent, the iterated local search and the GA's entry point.

Every move's change of the objective is exact in O(1). A move is taken when it lowers the
objective, or leaves it unchanged and lowers the tie-break (the same sum with the max
replaced by the sum of route times), so that in min-max problems the routes off the
critical one keep improving; the objective never increases. In :func:`improve_routes` and
:func:`iterated_local_search` no move empties a drone, and an idle drone only gets tasks
when ``allow_new``, so the number of drones that fly stays fixed;
:func:`fleet_local_search` (the GA's) prices each flying drone (q1) and lets Or-opt empty
a route or open an idle drone within the fleet bounds.

Inputs are trusted (this is a hot path): int64 chromosomes with ``alloc`` in
``0..m-1``, float64 ``(m+n, m+n)`` matrices. The first call compiles for a while, then
the kernels load from numba's on-disk cache.
"""

from mctp.solvers.upper.local_search.descent import (
    ACCEPT_SLACK,
    GRANULAR_TASKS,
    fleet_local_search,
    improve_chromosome,
    improve_routes,
    iterated_local_search,
)
from mctp.solvers.upper.local_search.neighbours import (
    Neighbours,
    granular_neighbours,
    station_neighbours,
)
from mctp.solvers.upper.local_search.state import FleetRules, Legs, Weights

__all__ = ["ACCEPT_SLACK", "GRANULAR_TASKS", "FleetRules", "Legs", "Neighbours", "Weights",
           "fleet_local_search", "granular_neighbours", "improve_chromosome",
           "improve_routes", "iterated_local_search", "station_neighbours"]
