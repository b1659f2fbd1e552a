"""The p-median MILPs (dense and nearest-candidate) against brute force and each other."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.scenario.siting import greedy_sites, p_median, solve_p_median, total_distance


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_p_median_equals_brute_force(seed):
    """On 12 demands and 7 candidates the MILP's total distance equals enumeration's."""
    rng = np.random.default_rng(seed)
    demands, sites = rng.uniform(0, 100, (12, 2)), rng.uniform(0, 100, (7, 2))
    dist = np.linalg.norm(demands[:, None] - sites[None], axis=2)
    for p in (1, 2, 3):
        chosen = solve_p_median(dist, p)
        assert len(chosen) == p
        best = min(dist[:, list(c)].min(axis=1).sum()
                   for c in itertools.combinations(range(7), p))
        assert dist[:, chosen].min(axis=1).sum() == pytest.approx(best, rel=1e-9)


def test_p_median_bad_p():
    """Asking for more sites than candidates is refused."""
    with pytest.raises(InputError, match="p must be in 1..3"):
        solve_p_median(np.ones((4, 3)), 5)


@pytest.mark.parametrize("seed", [0, 1])
def test_sparse_p_median_equals_dense_milp(seed):
    """The nearest-candidate MILP proves the dense MILP's optimum (120 x 150, p = 12)."""
    rng = np.random.default_rng(seed)
    demands, sites = rng.uniform(0, 1000, (120, 3)), rng.uniform(0, 1000, (150, 3))
    dist = np.linalg.norm(demands[:, None] - sites[None], axis=2)
    dense = p_median(dist, 12, method="dense")
    sparse = p_median(dist, 12, method="sparse")
    assert sparse.method == "sparse" and sparse.neighbours < 150
    assert sparse.objective == pytest.approx(dense.objective, rel=1e-9)
    assert sparse.lower_bound == pytest.approx(sparse.objective, rel=1e-9)
    assert sparse.objective == pytest.approx(total_distance(dist, sparse.sites), rel=1e-12)


def test_sparse_p_median_widens_until_proven():
    """Starting from 1 nearest candidate, K doubles until the bound meets the objective."""
    rng = np.random.default_rng(3)
    demands = rng.normal(0, 30, (40, 2))
    sites = np.vstack([rng.uniform(-300, 300, (60, 2)), [[0.0, 0.0], [5.0, 5.0]]])
    dist = np.linalg.norm(demands[:, None] - sites[None], axis=2)
    sparse = p_median(dist, 3, method="sparse", neighbours=1)
    assert sparse.neighbours > 1 and sparse.gap == pytest.approx(0.0, abs=1e-9)
    best = min(dist[:, list(c)].min(axis=1).sum()
               for c in itertools.combinations(range(62), 3))
    assert sparse.objective == pytest.approx(best, rel=1e-9)


def test_greedy_sites_bounds_the_optimum():
    """Greedy-add opens p distinct sites and is never better than the MILP."""
    rng = np.random.default_rng(5)
    dist = rng.uniform(0, 100, (30, 20))
    greedy = greedy_sites(dist, 4)
    assert len(set(greedy.tolist())) == 4
    assert total_distance(dist, greedy) >= p_median(dist, 4).objective - 1e-9


def test_p_median_bad_method():
    """An unknown method is refused, naming the choices."""
    with pytest.raises(InputError, match="choose from: auto, dense, sparse"):
        solve_p_median(np.ones((4, 3)), 2, method="fast")


def test_p_median_milp_stops_on_the_node_limit(monkeypatch, caplog):
    """Each sparse MILP gets the deterministic node limit; a solve that the wall-clock
    backstop cut instead returns its incumbent and says that the sites depend on the
    machine."""
    import scipy.optimize

    import mctp.scenario.siting as pm

    rng = np.random.default_rng(11)
    dist = np.linalg.norm(rng.uniform(0, 1000, (30, 2))[:, None]
                          - rng.uniform(0, 1000, (40, 2))[None], axis=2)
    real, seen = scipy.optimize.milp, []

    def recording(*args, **kwargs):
        seen.append(dict(kwargs["options"]))
        return real(*args, **kwargs)

    monkeypatch.setattr(scipy.optimize, "milp", recording)
    proven = p_median(dist, 4, method="sparse", neighbours=40)
    assert [o["node_limit"] for o in seen] == [pm.MILP_NODE_LIMIT]
    assert proven.gap == pytest.approx(0.0, abs=1e-9)

    def cut_by_the_clock(*args, **kwargs):
        result = real(*args, **kwargs)
        result.status, result.message = 1, "Time limit reached. (HiGHS Status 13)"
        return result

    monkeypatch.setattr(scipy.optimize, "milp", cut_by_the_clock)
    with caplog.at_level("WARNING", logger="mctp.scenario.siting"):
        cut = p_median(dist, 4, method="sparse", neighbours=40, time_limit_s=5.0)
    assert np.array_equal(cut.sites, proven.sites)
    assert "depend on this machine's speed" in caplog.text


def test_p_median_too_large_for_the_milp_is_greedy(monkeypatch):
    """Above MILP_MAX_PAIRS the sites are greedy-add's, with no bound claimed."""
    import mctp.scenario.siting as pm

    rng = np.random.default_rng(12)
    dist = rng.uniform(0, 100, (40, 60))
    monkeypatch.setattr(pm, "MILP_MAX_PAIRS", 40 * 10)
    solution = p_median(dist, 4, method="sparse", neighbours=16)
    assert solution.method == "greedy" and solution.lower_bound == -np.inf
    assert np.array_equal(solution.sites, greedy_sites(dist, 4))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_small_auto_is_the_full_milp_with_the_dense_sites(seed):
    """``auto`` on a small instance solves the full MILP through scipy (every candidate
    from the start, no Pyomo) and opens the sites of the Pyomo reference model."""
    rng = np.random.default_rng(seed)
    demands, sites = rng.uniform(0, 1000, (50, 2)), rng.uniform(0, 1000, (67, 2))
    dist = np.linalg.norm(demands[:, None] - sites[None], axis=2)
    auto = p_median(dist, 10)
    dense = p_median(dist, 10, method="dense")
    assert auto.method == "sparse" and auto.neighbours == 67
    assert auto.gap == pytest.approx(0.0, abs=1e-9)
    assert auto.sites.tolist() == dense.sites.tolist()
