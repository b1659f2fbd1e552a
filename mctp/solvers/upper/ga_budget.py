"""The GA's default budget by instance size (issue 11: the upper level at city scale).

Up to :data:`PAPER_TASKS` tasks the defaults are the paper-scale ones, population 100,
200 generations and a descent for 30% of the offspring (the paper's cases, 8-50 tasks,
and the 200-task real-scale case keep exactly the plans they had). Above, a
generation's cost grows faster than the number of tasks n (every descent is O(n) a pass
over granular neighbourhoods, and the matrices stop fitting in the cache), so the
defaults shrink to keep a default solve about linear in n:

==========  ==========  =======================  ============  =========================
tasks       population  generations              offspring_ls  CPU s (hold-free, measured)
==========  ==========  =======================  ============  =========================
<= 200      100         200                      0.3           ~6 at 50, ~100 at 200
> 200       20          20 sqrt(1000 / n), >= 10 0.1           ~11 at 500, ~40 at 1,000
==========  ==========  =======================  ============  =========================

Why not smaller already at 200 tasks: on rs200 (200 tasks, 20 stations, seeds 1-3) the
paper-scale defaults average F 4.085 in about 100 CPU s; population 30 with 60
generations averages 4.279 in 7 CPU s (+4.7%) and with 200 generations 4.194 in 25 CPU
s: the population's diversity matters there, and the issue asks for no worse F at 200
tasks. ``--param population=30 --param generations=60 --param offspring_ls=0.2`` is the
fast setting at that size. At 1,000 tasks the memetic search of the best pays more than
the offspring descents (euclid1000, seed 1, at about 40 CPU s: 20 x 20 with 10%
offspring descents F 7.326, 12 x 20 with 25% 7.340, 30 x 12 with 20% 7.436).

Every value is only a default: ``--param population=...`` etc. override it, and a time
limit is honoured whatever the budget. The budget is a number of generations, not
seconds, so that the same seed gives the same plan on any machine.
"""

from __future__ import annotations

import math

#: Instances up to this many tasks get the paper-scale defaults.
PAPER_TASKS = 200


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
    return {"population": 20, "generations": max(10, round(20 * math.sqrt(1000 / n_tasks))),
            "offspring_ls": 0.1}
