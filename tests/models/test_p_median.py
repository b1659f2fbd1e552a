"""The p-median MILP against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.models.p_median import solve_p_median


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
