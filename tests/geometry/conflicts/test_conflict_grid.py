"""The paper's dt-grid state-time graph, and what it misses against the exact sets."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mctp.geometry.conflicts.offsets import (
    compare_grid_to_exact,
    forbidden_offsets,
    grid_forbidden_offsets,
    grid_leg_hover_steps,
    offset_steps,
)
from mctp.geometry.flight.trajectory import Trajectory
from mctp.scenario.definition import ConflictRules
from tests.geometry.conflicts.test_conflict_oracle import gauge, polylines, straight

GRID = ConflictRules(separation_m=20.0, dt_s=10.0, mode="grid")


def _grid_by_loops(a: Trajectory, b: Trajectory, rules: ConflictRules) -> list[int]:
    """The grid steps by explicit loops over steps and departure differences."""
    dt = rules.dt_s
    steps_a = int(np.floor(a.duration_s / dt + 1e-9))
    steps_b = int(np.floor(b.duration_s / dt + 1e-9))
    found = []
    for c in range(-steps_b, steps_a + 1):
        for i in range(steps_a + 1):
            j = i - c
            if 0 <= j <= steps_b:
                delta = a.position_at(a.start_s + i * dt) - b.position_at(b.start_s + j * dt)
                if gauge(delta, rules) <= rules.separation_m:
                    found.append(c)
                    break
    return found


@settings(max_examples=60, deadline=None)
@given(polylines(max_segments=4, max_duration_s=8.0), polylines(max_segments=4),
       st.sampled_from([1.0, 2.5]), st.sampled_from(["sphere", "cylinder"]))
def test_grid_steps_match_loops_and_lie_in_the_exact_set(a, b, dt, shape):
    """Grid steps equal an explicit loop, and every grid step is an exact conflict."""
    rules = ConflictRules(separation_m=20.0, dt_s=dt, mode="grid", shape=shape)
    b = Trajectory(b.t_s, b.xyz_m - b.xyz_m.mean(axis=0) + a.xyz_m.mean(axis=0))
    grid = grid_forbidden_offsets(a, b, rules)
    assert grid.tolist() == _grid_by_loops(a, b, rules)
    departure_difference = forbidden_offsets(a, b, rules) + (b.start_s - a.start_s)
    exact = offset_steps(departure_difference, dt)
    assert set(grid.tolist()) <= set(exact.tolist())


def test_grid_misses_a_crossing_at_15_mps():
    """Two drones crossing at 15 m/s between grid steps: the grid sees nothing."""
    a = straight([-75, 0, 50], [75, 0, 50], 0.0, 10.0)  # at the crossing at t = 5 s
    b = straight([0, -75, 50], [0, 75, 50], 0.0, 10.0)
    assert grid_forbidden_offsets(a, b, GRID).size == 0
    exact = forbidden_offsets(a, b, GRID)
    half = np.sqrt(2.0) * 20.0 / 15.0
    np.testing.assert_allclose(exact, [[-half, half]], atol=1e-9)
    assert offset_steps(exact, GRID.dt_s).tolist() == [0]


def test_grid_sees_a_meeting_on_a_step():
    """Drones at the same point at a whole step are a grid conflict."""
    a = straight([-150, 0, 50], [150, 0, 50], 0.0, 20.0)  # at the crossing at t = 10 s
    b = straight([0, -150, 50], [0, 150, 50], 0.0, 20.0)
    assert grid_forbidden_offsets(a, b, GRID).tolist() == [0]


def test_grid_leg_hover_steps():
    """A leg is near a hover point at the steps where its position is within separation."""
    leg = straight([0, 0, 50], [300, 0, 50], 0.0, 20.0)  # 15 m/s
    assert grid_leg_hover_steps(leg, [150, 5, 50], GRID).tolist() == [1]
    assert grid_leg_hover_steps(leg, [0, 0, 50], GRID).tolist() == [0]
    assert grid_leg_hover_steps(leg, [75, 0, 50], GRID).tolist() == []


def test_offset_steps():
    """Whole steps inside closed intervals, ends included."""
    steps = offset_steps(np.array([[-10.0, 0.0], [15.0, 19.0], [25.0, 41.0]]), 10.0)
    assert steps.tolist() == [-1, 0, 3, 4]


@pytest.fixture(scope="module")
def virtual_leg_pairs(virtual_flight_data):
    """400 seeded pairs of paper-virtual legs with four distinct terminals, close enough
    (bounding boxes within the separation) to possibly meet."""
    data = virtual_flight_data
    rng = np.random.default_rng(11)
    pairs = []
    while len(pairs) < 400:
        k1, j1, k2, j2 = rng.choice(data.n_terminals, 4, replace=False)
        a, b = data.leg(k1, j1), data.leg(k2, j2)
        if ((a.xyz_m.min(0) <= b.xyz_m.max(0) + 20) & (b.xyz_m.min(0) <= a.xyz_m.max(0) + 20)
                ).all():
            pairs.append((a, b))
    return pairs


def test_grid_misses_conflicts_on_paper_virtual(virtual_leg_pairs):
    """Count the (leg pair, step) conflicts the 10 s grid misses on paper-virtual."""
    comparison = compare_grid_to_exact(virtual_leg_pairs, GRID)
    print("\ngrid vs exact on paper-virtual:", json.dumps(comparison.to_json()))
    assert comparison.pairs == 400
    assert comparison.invented_cases == 0
    assert comparison.exact_cases >= comparison.grid_cases
    assert comparison.missed_cases > 0
    assert comparison.missed_cases == comparison.exact_cases - comparison.grid_cases
