"""The paper's state-time graph: conflicts on a grid of ``dt_s`` time steps.

Time runs in steps of ``rules.dt_s`` (10 s in the paper, section 2.2). A leg is seen at
its departure and every whole step after it while it is flying (``t = 0, dt, 2 dt, ...``
relative to its departure, up to its arrival). Two drones conflict at a step when they
are within the separation there (rule b; tangential contact included, as in
:mod:`mctp.geometry.conflicts.exact`), and a leg conflicts with a hover at a step when it
is within the separation of the hover point. :func:`grid_forbidden_offsets` gives the
conflicting departure differences in whole steps, the set ``T`` of the paper's eq. 8.

Between the steps the grid sees nothing: :func:`compare_grid_to_exact` counts the
conflicts it misses against the exact sets of :func:`~mctp.geometry.conflicts.exact.
forbidden_offsets`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mctp.domain.types import ConflictRules, within
from mctp.geometry.conflicts.exact import (
    box_margin_m,
    check_point,
    check_rules,
    forbidden_offsets_many,
)
from mctp.geometry.flight.trajectory import Trajectory

#: Pairs of grid samples compared at once (bounds the temporary memory).
_BLOCK = 1 << 20


def grid_samples(trajectory: Trajectory, dt_s: float) -> np.ndarray:
    """Positions ``(k, 3)`` at ``start_s + i dt_s`` for ``i = 0 .. floor(duration / dt)``."""
    steps = int(math.floor(trajectory.duration_s / dt_s + 1e-9))
    return trajectory.position_at(trajectory.start_s + dt_s * np.arange(steps + 1))


def grid_forbidden_offsets(a: Trajectory, b: Trajectory, rules: ConflictRules) -> np.ndarray:
    """Departure differences, in whole steps, at which two legs conflict on the grid.

    With B departing ``c`` steps after A (departures at ``a.start_s`` and
    ``b.start_s``), A's step ``i`` and B's step ``i - c`` are at the same time; ``c`` is
    recorded when the two positions there are within the separation. For legs that
    start at 0 (as :meth:`~mctp.geometry.legs.flight_data.FlightData.leg` gives), ``c dt_s``
    is the offset ``d`` of :func:`~mctp.geometry.conflicts.exact.forbidden_offsets`; in
    general the departure difference is ``d + b.start_s - a.start_s``.

    Parameters
    ----------
    a, b
        The legs (each departs at its ``start_s``).
    rules
        Separation rules; ``dt_s`` is the step.

    Returns
    -------
    numpy.ndarray
        Sorted distinct ``int64`` steps ``c`` (read-only).
    """
    check_rules(rules)
    samples_a = grid_samples(a, rules.dt_s)
    samples_b = grid_samples(b, rules.dt_s)
    margin = box_margin_m(rules)
    found: list[np.ndarray] = []
    rows = max(1, _BLOCK // samples_b.shape[0])
    for first in range(0, samples_a.shape[0], rows):
        block = samples_a[first:first + rows]
        delta = block[:, None, :] - samples_b[None, :, :]
        near = (np.abs(delta) <= margin).all(axis=-1)
        near[near] = within(delta[near], rules)
        i, j = np.nonzero(near)
        found.append(i + first - j)
    steps = np.unique(np.concatenate(found)).astype(np.int64)
    steps.setflags(write=False)
    return steps


def grid_leg_hover_steps(leg: Trajectory, point: Sequence[float] | np.ndarray,
                         rules: ConflictRules) -> np.ndarray:
    """Steps after the leg's departure at which it is within separation of a point.

    Returns
    -------
    numpy.ndarray
        Sorted ``int64`` step indices (read-only).
    """
    check_rules(rules)
    target = check_point(point, "point")
    steps = np.flatnonzero(within(grid_samples(leg, rules.dt_s) - target, rules))
    steps = steps.astype(np.int64)
    steps.setflags(write=False)
    return steps


def offset_steps(intervals: np.ndarray, dt_s: float, tolerance_s: float = 1e-9) -> np.ndarray:
    """Whole steps ``c`` with ``c dt_s`` in one of the closed ``intervals`` ``(k, 2)``.

    ``tolerance_s`` widens each interval so that rounding never drops a step at an end.
    """
    intervals = np.asarray(intervals, dtype=float).reshape(-1, 2)
    first = np.ceil((intervals[:, 0] - tolerance_s) / dt_s).astype(np.int64)
    last = np.floor((intervals[:, 1] + tolerance_s) / dt_s).astype(np.int64)
    if intervals.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.concatenate([np.arange(start, stop + 1)
                                     for start, stop in zip(first, last, strict=True)]))


@dataclass(frozen=True)
class GridComparison:
    """How the paper's grid compares with the exact forbidden sets over leg pairs.

    A *case* is a (leg pair, departure difference ``c`` in whole steps) that conflicts:
    an *exact case* has ``c dt_s`` in the exact forbidden set, a *grid case* is one that
    :func:`grid_forbidden_offsets` finds. The grid sees real positions, so its cases are
    exact cases too (``invented_cases`` is 0 up to rounding).

    Parameters
    ----------
    dt_s, separation_m
        The rules compared under.
    pairs
        Leg pairs compared.
    pairs_with_forbidden_offsets
        Pairs whose exact forbidden set is not empty.
    pairs_in_conflict
        Pairs with at least one exact case.
    pairs_missed_entirely
        Pairs with exact cases of which the grid finds none.
    exact_cases, grid_cases, missed_cases, invented_cases
        Exact cases, grid cases, exact cases the grid does not find, and grid cases that
        are not exact.
    """

    dt_s: float
    separation_m: float
    pairs: int
    pairs_with_forbidden_offsets: int
    pairs_in_conflict: int
    pairs_missed_entirely: int
    exact_cases: int
    grid_cases: int
    missed_cases: int
    invented_cases: int

    @property
    def missed_share(self) -> float:
        """Share of the exact cases that the grid misses."""
        return self.missed_cases / self.exact_cases if self.exact_cases else 0.0

    def to_json(self) -> dict:
        """Return the figures as a JSON-ready dict."""
        return {"dt_s": self.dt_s, "separation_m": self.separation_m, "pairs": self.pairs,
                "pairs_with_forbidden_offsets": self.pairs_with_forbidden_offsets,
                "pairs_in_conflict": self.pairs_in_conflict,
                "pairs_missed_entirely": self.pairs_missed_entirely,
                "exact_cases": self.exact_cases, "grid_cases": self.grid_cases,
                "missed_cases": self.missed_cases, "invented_cases": self.invented_cases,
                "missed_share": round(self.missed_share, 4)}


def compare_grid_to_exact(pairs: Sequence[tuple[Trajectory, Trajectory]],
                          rules: ConflictRules) -> GridComparison:
    """Count the conflicting (leg pair, step) cases the grid misses against the exact sets.

    Parameters
    ----------
    pairs
        Leg pairs ``(a, b)``.
    rules
        Separation rules; ``dt_s`` is the grid step.
    """
    exact_sets = forbidden_offsets_many(pairs, rules)
    in_conflict = missed_entirely = exact_total = grid_total = missed = invented = 0
    with_offsets = sum(intervals.shape[0] > 0 for intervals in exact_sets)
    for (a, b), intervals in zip(pairs, exact_sets, strict=True):
        exact = offset_steps(intervals + (b.start_s - a.start_s), rules.dt_s)
        grid = grid_forbidden_offsets(a, b, rules)
        in_conflict += bool(exact.size)
        missed_entirely += bool(exact.size) and not grid.size
        exact_total += exact.size
        grid_total += grid.size
        missed += np.setdiff1d(exact, grid).size
        invented += np.setdiff1d(grid, exact).size
    return GridComparison(rules.dt_s, rules.separation_m, len(pairs), with_offsets,
                          in_conflict, missed_entirely, exact_total, grid_total, missed,
                          invented)
