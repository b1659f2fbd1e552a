"""The p-median problem: choose ``p`` sites minimising the total distance to demands.

Used to place charging stations among rooftop candidate sites (paper, section 4.1.1).
Solved as a sparse MILP (scipy's HiGHS) in which each demand may only be assigned to
its ``K`` nearest candidates, plus a catch-all variable priced at its ``(K+1)``-th
nearest distance; small instances (``auto`` up to :data:`DENSE_MAX_PAIRS` pairs) start
at ``K`` = every candidate, the classic full MILP. (``method="dense"`` builds that
full MILP with Pyomo instead, the independent reference formulation the tests compare
with: the same sites on every built-in preset tried, but slower, and Pyomo's import is
paid too.) The sparse problem is a relaxation of the full one, so its optimum is a
lower bound; when the opened sites' true total distance equals it, the answer is
proven optimal for the full problem, else ``K`` is doubled and the MILP solved again.

The answer depends on the input alone, never on the machine's speed or load: each MILP
stops at a deterministic work limit (:data:`MILP_NODE_LIMIT` branch-and-bound nodes,
its incumbent returned with HiGHS's bound), a sparse MILP over more than
:data:`MILP_MAX_PAIRS` demand-candidate pairs is not attempted (greedy sites instead,
:func:`greedy_sites`), and the time limit is only a wall-clock backstop that a
warning reports when it is hit. (A time limit alone would not do: a large instance's
root LP alone can take seconds, so a busy machine would stop at another incumbent and
open other stations.)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError

logger = logging.getLogger(__name__)

#: ``auto`` starts the sparse MILP at every candidate (the full MILP) up to this many
#: demand-candidate pairs.
DENSE_MAX_PAIRS = 20_000

#: Branch-and-bound nodes of one MILP solve (a deterministic work limit; instances of the
#: real-scale preset's size, hundreds of demands over about 1,500 roofs, are proven at
#: the root).
MILP_NODE_LIMIT = 2_000

#: The sparse MILP is solved up to this many demand-candidate pairs (``demands x K``);
#: above, greedy sites (:func:`greedy_sites`): a tiled city's million pairs at the
#: first ``K`` leave HiGHS without an incumbent within the time limit.
MILP_MAX_PAIRS = 250_000

#: Default wall-clock backstop of each MILP solve, in seconds (the node limit decides;
#: a solve cut by this instead depends on the machine, and says so in a warning).
TIME_BACKSTOP_S = 600.0

P_MEDIAN_METHODS = ("auto", "dense", "sparse")


@dataclass(frozen=True)
class PMedianSolution:
    """An answer of :func:`p_median`.

    Attributes
    ----------
    sites
        Sorted indices of the opened candidates.
    objective
        Total distance from every demand to its nearest opened site.
    lower_bound
        A proven lower bound on the optimum (equal to ``objective`` when optimal).
    method
        ``dense`` or ``sparse``: the formulation that produced the answer; ``greedy``
        when the instance is too large for the MILP (:data:`MILP_MAX_PAIRS`).
    neighbours
        Candidates per demand in the last sparse MILP (``n_candidates`` when dense).
    """

    sites: np.ndarray
    objective: float
    lower_bound: float
    method: str
    neighbours: int

    @property
    def gap(self) -> float:
        """Relative gap ``(objective - lower_bound) / objective`` (0 when optimal)."""
        return (self.objective - self.lower_bound) / max(abs(self.objective), 1e-12)


def total_distance(distance: np.ndarray, sites: np.ndarray) -> float:
    """Sum over demands of the distance to the nearest of ``sites``."""
    return float(np.asarray(distance)[:, np.asarray(sites, dtype=int)].min(axis=1).sum())


def solve_p_median(distance: np.ndarray, p: int, time_limit_s: float = TIME_BACKSTOP_S,
                   method: str = "auto") -> np.ndarray:
    """Indices of the ``p`` candidate sites that minimise the sum of demand distances.

    Parameters
    ----------
    distance
        ``(n_demands, n_candidates)`` distances from each demand point to each site.
    p
        Number of sites to open, ``1 <= p <= n_candidates``.
    time_limit_s
        Wall-clock backstop of each MILP solve (see the module docstring).
    method
        ``dense`` (Pyomo MILP over every pair), ``sparse`` (nearest-candidate MILP,
        proven optimal a posteriori) or ``auto`` (sparse, from every candidate up to
        :data:`DENSE_MAX_PAIRS` pairs).

    Returns
    -------
    numpy.ndarray
        Sorted indices of the opened candidates.

    Notes
    -----
    The classic formulation (ReVelle and Swain, 1970): y_j opens site j, x_ij assigns
    demand i to site j; min sum d_ij x_ij s.t. sum_j x_ij = 1, x_ij <= y_j, sum y_j = p.
    See :func:`p_median` for the sparse variant and the optimality certificate.
    """
    return p_median(distance, p, time_limit_s=time_limit_s, method=method).sites


def p_median(distance: np.ndarray, p: int, time_limit_s: float = TIME_BACKSTOP_S,
             method: str = "auto", neighbours: int | None = None) -> PMedianSolution:
    """Solve the p-median problem; the sites with their objective and proven bound.

    Parameters
    ----------
    distance
        ``(n_demands, n_candidates)`` distances from each demand point to each site.
    p
        Number of sites to open, ``1 <= p <= n_candidates``.
    time_limit_s
        HiGHS time limit (per MILP solve).
    method
        ``dense``, ``sparse`` or ``auto`` (see :func:`solve_p_median`).
    neighbours
        First ``K`` of the sparse MILP; default ``max(16, ceil(3 n_candidates / p))``.

    Returns
    -------
    PMedianSolution
        The opened sites, their total distance and a lower bound on the optimum.

    Notes
    -----
    Sparse formulation: for demand i let N_i be its K nearest candidates and c_i the
    distance to its (K+1)-th nearest. Variables y_j (binary), x_ij for j in N_i and a
    catch-all z_i (continuous in [0, 1]); min sum d_ij x_ij + sum c_i z_i s.t.
    sum_{j in N_i} x_ij + z_i = 1, x_ij <= y_j, sum y_j = p. Every full solution maps to
    one of no greater cost (a demand served beyond N_i costs at least c_i), so the
    sparse optimum bounds the full optimum from below; the opened sites' true total
    distance bounds it from above. Equal bounds prove optimality; otherwise K doubles
    (at ``K = n_candidates`` the sparse MILP is the full one) while the MILP stays
    within :data:`MILP_MAX_PAIRS` pairs. With a limit hit, the best incumbent is
    returned with HiGHS's dual bound; above :data:`MILP_MAX_PAIRS` at the first ``K``,
    greedy sites with no bound (``lower_bound = -inf``).
    """
    distance = np.asarray(distance, dtype=float)
    if distance.ndim != 2:
        raise InputError(f"p-median: distance must be 2-D, got shape {distance.shape}")
    n_dem, n_cand = distance.shape
    if not 1 <= p <= n_cand:
        raise InputError(f"p-median: p must be in 1..{n_cand}, got {p}")
    if method not in P_MEDIAN_METHODS:
        raise InputError(f"p-median: unknown method '{method}'; choose from: "
                         f"{', '.join(P_MEDIAN_METHODS)}")
    if method == "dense":
        sites = _dense_milp(distance, p, time_limit_s)
        value = total_distance(distance, sites)
        return PMedianSolution(sites, value, value, "dense", n_cand)
    order = np.argsort(distance, axis=1, kind="stable")
    sorted_d = np.take_along_axis(distance, order, axis=1)
    if neighbours is None and method == "auto" and n_dem * n_cand <= DENSE_MAX_PAIRS:
        neighbours = n_cand  # the full MILP
    if neighbours is None:
        neighbours = max(16, int(np.ceil(3.0 * n_cand / p)))
    if neighbours < 1:
        raise InputError(f"p-median: neighbours must be >= 1, got {neighbours}")
    k = min(n_cand, neighbours)
    if n_dem * k > MILP_MAX_PAIRS:
        logger.warning("p-median: %d demands x %d nearest candidates is over %d pairs; "
                       "greedy sites", n_dem, k, MILP_MAX_PAIRS)
        sites = greedy_sites(distance, p)
        return PMedianSolution(sites, total_distance(distance, sites), -np.inf, "greedy", k)
    while True:
        sites, bound, solved = _sparse_milp(distance, order, sorted_d, p, k, time_limit_s)
        value = total_distance(distance, sites)
        if (value <= bound + 1e-9 * max(value, 1.0) or not solved or k == n_cand
                or n_dem * min(n_cand, 2 * k) > MILP_MAX_PAIRS):
            break
        logger.info("p-median: %d nearest candidates give %.6g > %.6g; doubling", k,
                    value, bound)
        k = min(n_cand, 2 * k)
    return PMedianSolution(sites, value, min(bound, value), "sparse", k)


def _dense_milp(distance: np.ndarray, p: int, time_limit_s: float) -> np.ndarray:
    """The classic dense MILP with Pyomo and HiGHS (the reference formulation)."""
    import pyomo.environ as pyo

    n_dem, n_cand = distance.shape
    m = pyo.ConcreteModel()
    m.I = pyo.RangeSet(0, n_dem - 1)
    m.J = pyo.RangeSet(0, n_cand - 1)
    m.x = pyo.Var(m.I, m.J, bounds=(0, 1))
    m.y = pyo.Var(m.J, domain=pyo.Binary)
    m.obj = pyo.Objective(expr=sum(distance[i, j] * m.x[i, j] for i in m.I for j in m.J))
    m.assign = pyo.Constraint(m.I, rule=lambda m, i: sum(m.x[i, j] for j in m.J) == 1)
    m.open = pyo.Constraint(m.I, m.J, rule=lambda m, i, j: m.x[i, j] <= m.y[j])
    m.count = pyo.Constraint(expr=sum(m.y[j] for j in m.J) == p)
    solver = pyo.SolverFactory("appsi_highs")
    solver.config.time_limit = time_limit_s
    solver.highs_options = {"mip_max_nodes": MILP_NODE_LIMIT}
    solver.config.load_solution = True
    solver.solve(m)
    opened = [j for j in range(n_cand) if pyo.value(m.y[j]) > 0.5]
    return np.array(sorted(opened), dtype=int)


def _sparse_milp(distance: np.ndarray, order: np.ndarray, sorted_d: np.ndarray, p: int,
                 k: int, time_limit_s: float) -> tuple[np.ndarray, float, bool]:
    """Sites, lower bound and whether solved to optimality: the K-nearest MILP."""
    import scipy.sparse as sp
    from scipy.optimize import Bounds, LinearConstraint, milp

    n_dem, n_cand = distance.shape
    near = order[:, :k]
    n_x = n_dem * k
    has_far = k < n_cand
    n_z = n_dem if has_far else 0
    far_cost = sorted_d[:, k] if has_far else np.zeros(0)
    cost = np.concatenate([np.zeros(n_cand), sorted_d[:, :k].ravel(), far_cost])
    x_cols = n_cand + np.arange(n_x)
    rows_assign = np.concatenate([np.repeat(np.arange(n_dem), k), np.arange(n_z)])
    cols_assign = np.concatenate([x_cols, n_cand + n_x + np.arange(n_z)])
    # rows: n_dem assignment rows, n_x linking rows x_ij - y_j <= 0, one count row
    link_rows = n_dem + np.arange(n_x)
    rows = np.concatenate([rows_assign, link_rows, link_rows,
                           np.full(n_cand, n_dem + n_x)])
    cols = np.concatenate([cols_assign, x_cols, near.ravel(), np.arange(n_cand)])
    vals = np.concatenate([np.ones(rows_assign.size), np.ones(n_x), -np.ones(n_x),
                           np.ones(n_cand)])
    n_vars = n_cand + n_x + n_z
    a = sp.csr_matrix((vals, (rows, cols)), shape=(n_dem + n_x + 1, n_vars))
    lower = np.concatenate([np.ones(n_dem), np.full(n_x, -np.inf), [p]])
    upper = np.concatenate([np.ones(n_dem), np.zeros(n_x), [p]])
    integrality = np.concatenate([np.ones(n_cand), np.zeros(n_x + n_z)])
    res = milp(cost, constraints=LinearConstraint(a, lower, upper), integrality=integrality,
               bounds=Bounds(0.0, 1.0),
               options={"mip_rel_gap": 0.0, "time_limit": time_limit_s,
                        "node_limit": MILP_NODE_LIMIT, "disp": False})
    timed_out = "time limit" in str(res.message).lower()
    if timed_out:
        logger.warning("p-median: the %.0f s wall-clock backstop was hit (%s): these "
                       "sites depend on this machine's speed", time_limit_s, res.message)
    if res.x is None:
        logger.warning("p-median: HiGHS found no incumbent (%s); greedy sites", res.message)
        return greedy_sites(distance, p), -np.inf, False
    if res.status != 0 and not timed_out:
        logger.warning("p-median: %s; returning the incumbent", res.message)
    sites = np.flatnonzero(res.x[:n_cand] > 0.5)
    if res.status == 0:
        return sites.astype(int), float(res.fun), True
    bound = getattr(res, "mip_dual_bound", None)
    return sites.astype(int), float(-np.inf if bound is None else bound), False


def greedy_sites(distance: np.ndarray, p: int) -> np.ndarray:
    """Greedy-add heuristic: open, one at a time, the site that lowers the total most.

    Parameters
    ----------
    distance
        ``(n_demands, n_candidates)`` distances.
    p
        Number of sites to open.

    Returns
    -------
    numpy.ndarray
        Sorted indices of the opened candidates (a feasible, not optimal, answer).
    """
    distance = np.asarray(distance, dtype=float)
    best = np.full(distance.shape[0], np.inf)
    opened: list[int] = []
    for _ in range(p):
        totals = np.minimum(best[:, None], distance).sum(axis=0)
        totals[opened] = np.inf
        j = int(np.argmin(totals))
        opened.append(j)
        best = np.minimum(best, distance[:, j])
    return np.array(sorted(opened), dtype=int)
