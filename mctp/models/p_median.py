"""The p-median problem: choose ``p`` sites minimising the total distance to demands.

Used to place charging stations among rooftop candidate sites (paper, section 4.1.1).
Solved exactly as a MILP with Pyomo and HiGHS.
"""

from __future__ import annotations

import numpy as np

from mctp.errors import InputError


def solve_p_median(distance: np.ndarray, p: int, time_limit_s: float = 60.0) -> np.ndarray:
    """Indices of the ``p`` candidate sites that minimise the sum of demand distances.

    Parameters
    ----------
    distance
        ``(n_demands, n_candidates)`` distances from each demand point to each site.
    p
        Number of sites to open, ``1 <= p <= n_candidates``.
    time_limit_s
        HiGHS time limit.

    Returns
    -------
    numpy.ndarray
        Sorted indices of the opened candidates.

    Notes
    -----
    The classic formulation (ReVelle and Swain, 1970): y_j opens site j, x_ij assigns
    demand i to site j; min sum d_ij x_ij s.t. sum_j x_ij = 1, x_ij <= y_j, sum y_j = p.
    """
    import pyomo.environ as pyo

    distance = np.asarray(distance, dtype=float)
    n_dem, n_cand = distance.shape
    if not 1 <= p <= n_cand:
        raise InputError(f"p-median: p must be in 1..{n_cand}, got {p}")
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
    solver.config.load_solution = True
    solver.solve(m)
    opened = [j for j in range(n_cand) if pyo.value(m.y[j]) > 0.5]
    return np.array(sorted(opened), dtype=int)
