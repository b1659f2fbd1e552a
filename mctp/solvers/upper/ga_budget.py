"""The GA's default budget and crossover by instance size (issue 11: the upper level at
city scale).

Up to :data:`PAPER_TASKS` tasks the defaults are the paper-scale ones, population 100,
200 generations, a descent for 30% of the offspring and the paper's crossover (the
paper's cases, 8-50 tasks, keep exactly the plans they had). From there to
:data:`ROUTE_TASKS` tasks the crossover is route exchange (:mod:`.route_crossover`):
children start near their parents, so the offspring descents are short and far fewer
generations reach a better F. Above, a generation's cost grows faster than the number
of tasks n (every descent is O(n) a pass over granular neighbourhoods, and the matrices
stop fitting in the cache), so the defaults shrink to keep a default solve about linear
in n:

======  ==========  ======================  ============  =========  ==========  ==============
tasks   population  generations             offspring_ls  crossover  neighbours  CPU s hold-free
======  ==========  ======================  ============  =========  ==========  ==============
<=100   100         200                     0.3           paper      20          ~6 at 50
101-    100         30                      0.3           routes     12          ~6 at 200
200
>200    20          20 sqrt(1000/n), >= 10  0.1           paper      20          ~11 at 500,
                                                                                 ~25 at 1,000
======  ==========  ======================  ============  =========  ==========  ==============

Measured on rs200 (200 tasks, 20 stations, hold-free, seeds 1-3; benchmarks/upper_scale.py):
the paper-scale defaults (paper crossover, 100 x 200) averaged F 4.0850 in about 100 CPU
s; route exchange with 100 x 30 averages 3.9858 in 10-11 CPU s (100 x 20: 4.065; 60 x
40: 4.023; 100 x 20 with 50% descents: 4.006; all with the granular search), and with
12 granular neighbours instead of 20 3.9725 in 6 CPU s (seeds 4-6: 3.9414 against
4.0128 with 20). Above 200
tasks the paper's crossover stays: with 20 individuals and a descent for only 10% of the
offspring route exchange lost there (euclid1000, 20 x 20, seeds 1-3: F 7.44 against
7.22; euclid500, seed 1: 5.647 against 5.701). At 1,000 tasks the memetic search of
the best pays more than the offspring descents (euclid1000, seed 1, at about 40 CPU s:
20 x 20 with 10% offspring descents F 7.326, 12 x 20 with 25% 7.340, 30 x 12 with 20%
7.436).

Every value is only a default: ``--param population=...`` etc. override it, and a time
limit is honoured whatever the budget. The budget is a number of generations, not
seconds, so that the same seed gives the same plan on any machine.
"""

from __future__ import annotations

import math

#: Instances up to this many tasks get the paper-scale defaults.
PAPER_TASKS = 100

#: Instances above :data:`PAPER_TASKS` up to this many get route exchange, 100 x 30 and
#: 12 granular neighbours.
ROUTE_TASKS = 200


def sized_defaults(n_tasks: int) -> dict[str, float | int | str]:
    """The default ``population``, ``generations``, ``offspring_ls``, ``crossover`` and
    ``neighbours``.

    Parameters
    ----------
    n_tasks
        Tasks of the instance.

    Returns
    -------
    dict
        ``{"population": int, "generations": int, "offspring_ls": float,
        "crossover": "paper" | "routes", "neighbours": int}``.
    """
    if n_tasks <= PAPER_TASKS:
        return {"population": 100, "generations": 200, "offspring_ls": 0.3,
                "crossover": "paper", "neighbours": 20}
    if n_tasks <= ROUTE_TASKS:
        return {"population": 100, "generations": 30, "offspring_ls": 0.3,
                "crossover": "routes", "neighbours": 12}
    return {"population": 20, "generations": max(10, round(20 * math.sqrt(1000 / n_tasks))),
            "offspring_ls": 0.1, "crossover": "paper", "neighbours": 20}
