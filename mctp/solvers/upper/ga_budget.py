"""The GA's default budget and crossover by instance size.

Up to :data:`PAPER_TASKS` tasks the defaults are the paper-scale ones: population 100,
200 generations, a descent for 30% of the offspring and the paper's crossover. From there
to :data:`ROUTE_TASKS` tasks the crossover is route exchange (:mod:`.route_crossover`):
children start near their parents, so the offspring descents are short and far fewer
generations (30) reach a better F; 12 granular neighbours instead of 20 are as good there
and cheaper. Above, a generation's cost grows faster than the number of tasks n (every
descent is a pass over granular neighbourhoods, and the matrices stop fitting in the
cache), so the defaults shrink to keep a default solve about linear in n; the paper's
crossover stays there, as route exchange did worse with so small a population and so
few offspring descents:

======  ==========  ======================  ============  =========  ==========
tasks   population  generations             offspring_ls  crossover  neighbours
======  ==========  ======================  ============  =========  ==========
<=100   100         200                     0.3           paper      20
101-    100         30                      0.3           routes     12
200
>200    20          20 sqrt(1000/n), >= 10  0.1           paper      20
======  ==========  ======================  ============  =========  ==========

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
