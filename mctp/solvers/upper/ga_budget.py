"""The GA's default budget by instance size (issue 11: the upper level at city scale).

Up to :data:`PAPER_TASKS` tasks (the paper's cases: 8-50 tasks) the defaults are the
paper-scale ones, population 100, 200 generations and a descent for 30% of the
offspring. Above, a generation's cost grows with the number of tasks n (every descent is
O(n) a pass over granular neighbourhoods, on matrices that stop fitting in the cache), so
the defaults shrink to keep a default solve about linear in n:

==========  ==========  ======================  ============  ==========================
tasks       population  generations             offspring_ls  CPU s (hold-free, measured)
==========  ==========  ======================  ============  ==========================
<= 100      100         200                     0.3           ~6 at 50 tasks
101 - 200   30          60                      0.2           ~7-8 at 200 / 20 stations
> 200       20          20 sqrt(1000 / n), >=10 0.1           ~38 at 1,000 / 100
==========  ==========  ======================  ============  ==========================

A small population with more generations found better plans per second than the paper's
100 at 200 tasks (rs200, seed 1: F 4.097 in 8 CPU s against 4.105 in 107 CPU s with
100 x 200). At 1,000 tasks a generation costs about 15 times what it does at 200 (its
descents are 5 times longer and the 1,100 x 1,100 matrices no longer fit in the cache),
so the generations shrink as 1 / sqrt(n) and fewer offspring get a descent: the memetic
search of the best pays more there (euclid1000, seed 1, at about 40 CPU s: 20 x 20 with
10% offspring descents F 7.326, 12 x 20 with 25% 7.340, 30 x 12 with 20% 7.436).
Every value is only a default: ``--param population=...`` etc. override it, and a time
limit is honoured whatever the budget. The budget is a number of generations, not
seconds, so that the same seed gives the same plan on any machine.
"""

from __future__ import annotations

import math

#: Instances up to this many tasks get the paper-scale defaults.
PAPER_TASKS = 100


def sized_defaults(n_tasks: int) -> dict[str, float]:
    """The default ``population``, ``generations`` and ``offspring_ls`` for ``n_tasks``.

    Parameters
    ----------
    n_tasks
        Tasks of the instance.

    Returns
    -------
    dict
        ``{"population": int, "generations": int, "offspring_ls": float}``.
    """
    if n_tasks <= PAPER_TASKS:
        return {"population": 100, "generations": 200, "offspring_ls": 0.3}
    if n_tasks <= 200:
        return {"population": 30, "generations": 60, "offspring_ls": 0.2}
    return {"population": 20, "generations": max(10, round(20 * math.sqrt(1000 / n_tasks))),
            "offspring_ls": 0.1}
