"""The GA's default budget and crossover by instance size."""

from __future__ import annotations

from mctp.solvers.upper.deap_ga import DeapConfig, resolved_config
from mctp.solvers.upper.ga_budget import PAPER_TASKS, ROUTE_TASKS, sized_defaults


def test_paper_sizes_keep_the_paper_scale_defaults():
    """Up to PAPER_TASKS tasks: population 100, 200 generations, 30% offspring descents,
    the paper's crossover."""
    for n in (1, 8, 50, PAPER_TASKS):
        assert sized_defaults(n) == {"population": 100, "generations": 200,
                                     "offspring_ls": 0.3, "crossover": "paper",
                                     "neighbours": 20}


def test_route_exchange_sizes_run_fewer_generations():
    """From PAPER_TASKS + 1 to ROUTE_TASKS: route exchange, and fewer generations."""
    for n in (PAPER_TASKS + 1, ROUTE_TASKS):
        cfg = sized_defaults(n)
        assert cfg["crossover"] == "routes"
        assert cfg["generations"] < sized_defaults(PAPER_TASKS)["generations"]


def test_larger_instances_get_a_budget_that_shrinks_with_size():
    """Above: a smaller population, and generations that never grow with n (>= 10)."""
    sizes = (ROUTE_TASKS + 1, 500, 1000, 2000, 10**5)
    gens = [sized_defaults(n)["generations"] for n in sizes]
    assert gens == sorted(gens, reverse=True) and min(gens) >= 10
    assert all(sized_defaults(n)["population"] < 100 for n in sizes)
    # work ~ population x generations x n: about linear, not quadratic, in n
    work = [sized_defaults(n)["population"] * sized_defaults(n)["generations"] * n
            for n in (ROUTE_TASKS + 1, 5 * (ROUTE_TASKS + 1))]
    assert work[1] / work[0] <= 5.0 + 1e-9


def test_explicit_values_win_over_the_sized_defaults():
    """A value the user gives is kept; only the unset ones are filled in."""
    cfg = resolved_config(DeapConfig(generations=7, crossover="routes"), 1000)
    assert cfg.generations == 7 and cfg.crossover == "routes"
    assert cfg.population == sized_defaults(1000)["population"]
    assert resolved_config(None, 50).population == 100
    assert resolved_config(None, 150).crossover == "routes"
