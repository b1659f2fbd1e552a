"""Exact forbidden offsets between trajectories, against dense brute-force sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mctp.errors import InputError
from mctp.geometry.conflicts.offsets import (
    ForbiddenOffsetCache,
    forbidden_offsets,
    forbidden_offsets_many,
    reversed_offsets,
    union_of_intervals,
)
from mctp.geometry.flight.trajectory import Trajectory
from mctp.scenario.definition import ConflictRules
from tests.geometry.conflicts.test_conflict_oracle import (
    assert_offsets_match_sampling,
    polylines,
    straight,
)

SPHERE = ConflictRules(separation_m=20.0)
CYLINDER = ConflictRules(separation_m=20.0, shape="cylinder", vertical_separation_m=10.0)
PROPERTY = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def nearby_pairs(draw) -> tuple[Trajectory, Trajectory]:
    """Two random polylines, the second moved near the first so that they often meet."""
    a = draw(polylines())
    b = draw(polylines())
    shift = np.array([draw(st.floats(-25.0, 25.0)) for _ in range(3)])
    moved = b.xyz_m - b.xyz_m.mean(axis=0) + a.xyz_m.mean(axis=0) + shift
    return a, Trajectory(b.t_s, moved)


@PROPERTY
@given(nearby_pairs())
def test_random_pairs_sphere_match_sampling(pair):
    """Random multi-segment pairs: sphere offsets agree with dense sampling."""
    a, b = pair
    assert_offsets_match_sampling(a, b, forbidden_offsets(a, b, SPHERE), SPHERE)


@PROPERTY
@given(nearby_pairs())
def test_random_pairs_cylinder_match_sampling(pair):
    """Random multi-segment pairs: cylinder offsets agree with dense sampling."""
    a, b = pair
    assert_offsets_match_sampling(a, b, forbidden_offsets(a, b, CYLINDER), CYLINDER)


@PROPERTY
@given(nearby_pairs(), st.floats(-30.0, 30.0))
def test_reverse_and_shift(pair, shift):
    """Swapping the legs negates the set; delaying B by s moves every offset by -s."""
    a, b = pair
    forward = forbidden_offsets(a, b, SPHERE)
    backward = forbidden_offsets(b, a, SPHERE)
    assert backward.shape == forward.shape
    np.testing.assert_allclose(backward, reversed_offsets(forward), atol=1e-7)
    delayed = forbidden_offsets(a, b.shifted(shift), SPHERE)
    assert delayed.shape == forward.shape
    np.testing.assert_allclose(delayed, forward - shift, atol=1e-7)


def _turn(points: list[list[float]], speed: float, t0: float = 0.0) -> Trajectory:
    """A polyline through ``points`` flown at constant ``speed`` from ``t0``."""
    xyz = np.array(points, dtype=float)
    lengths = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return Trajectory(t0 + np.concatenate(([0.0], np.cumsum(lengths) / speed)), xyz)


ENCOUNTERS = {
    "crossing": (straight([-150, 0, 50], [150, 0, 50], 0, 20),
                 straight([0, -150, 50], [0, 150, 50], 0, 20)),
    "crossing-climbing": (straight([-150, 0, 40], [150, 0, 60], 0, 20),
                          straight([0, -150, 60], [0, 150, 45], 0, 25)),
    "head-on": (straight([-150, 0, 50], [150, 0, 50], 0, 20),
                straight([150, 3, 50], [-150, 3, 50], 0, 20)),
    "overtaking": (straight([0, 0, 50], [150, 0, 50], 0, 20),
                   straight([0, 5, 50], [150, 5, 50], 0, 10)),
    "parallel-5m-above": (straight([0, 0, 50], [300, 0, 50], 0, 20),
                          straight([0, 0, 55], [300, 0, 55], 0, 20)),
    "parallel-12m-above": (straight([0, 0, 50], [300, 0, 50], 0, 20),
                           straight([0, 0, 62], [300, 0, 62], 0, 20)),
    "turns": (_turn([[0, 0, 40], [100, 0, 40], [100, 100, 50], [0, 120, 50]], 15.0),
              _turn([[120, 50, 45], [40, 50, 45], [40, -40, 45], [-30, -40, 60]], 12.0, 3.0)),
    "hover-then-fly": (Trajectory([0, 5, 15], [[0, 0, 50], [0, 0, 50], [150, 0, 50]]),
                       _turn([[60, -60, 50], [60, 60, 50]], 15.0)),
}


@pytest.mark.parametrize("rules", [SPHERE, CYLINDER], ids=["sphere", "cylinder"])
@pytest.mark.parametrize("name", list(ENCOUNTERS))
def test_named_encounters_match_sampling(name, rules):
    """Crossings, head-on, overtaking, parallel flights and turns agree with sampling."""
    a, b = ENCOUNTERS[name]
    assert_offsets_match_sampling(a, b, forbidden_offsets(a, b, rules), rules)


def test_crossing_in_closed_form():
    """Perpendicular crossing at 15 m/s: |d| <= sqrt(2) r / v."""
    a, b = ENCOUNTERS["crossing"]
    half = math.sqrt(2.0) * 20.0 / 15.0
    np.testing.assert_allclose(forbidden_offsets(a, b, SPHERE), [[-half, half]], atol=1e-9)


def test_head_on_in_closed_form():
    """Head-on on one line: every offset with overlapping flights conflicts."""
    a = straight([-150, 0, 50], [150, 0, 50], 0, 20)
    b = straight([150, 0, 50], [-150, 0, 50], 0, 20)
    np.testing.assert_allclose(forbidden_offsets(a, b, SPHERE), [[-20.0, 20.0]], atol=1e-9)


@pytest.mark.parametrize(("rules", "half"), [
    (SPHERE, math.sqrt(20.0 ** 2 - 5.0 ** 2) / 15.0),
    (CYLINDER, 20.0 / 15.0),
], ids=["sphere", "cylinder"])
def test_parallel_same_speed_in_closed_form(rules, half):
    """Same path 5 m apart vertically, same speed: |v d| within the horizontal allowance."""
    a, b = ENCOUNTERS["parallel-5m-above"]
    np.testing.assert_allclose(forbidden_offsets(a, b, rules), [[-half, half]], atol=1e-9)


def test_cylinder_vertical_allowance():
    """12 m apart vertically: a 20 m sphere conflicts, a 10 m high cylinder does not."""
    a, b = ENCOUNTERS["parallel-12m-above"]
    assert forbidden_offsets(a, b, SPHERE).shape[0] == 1
    assert forbidden_offsets(a, b, CYLINDER).shape == (0, 2)


def test_far_apart_is_empty():
    """Trajectories farther apart than the separation give no offsets."""
    a = straight([0, 0, 50], [100, 0, 50], 0, 10)
    b = straight([0, 30, 50], [100, 30, 50], 0, 10)
    out = forbidden_offsets(a, b, SPHERE)
    assert out.shape == (0, 2)
    assert not out.flags.writeable


def test_single_sample_trajectories():
    """A one-sample trajectory is a point at one instant."""
    a = Trajectory([2.0], [[0, 0, 50]])
    b = straight([-100, 0, 50], [100, 0, 50], 0, 10)
    # B is at x = -100 + 20 t; within 20 m of the origin for t in [4, 6]; at t = 2 - d.
    np.testing.assert_allclose(forbidden_offsets(a, b, SPHERE), [[-4.0, -2.0]], atol=1e-9)


def test_many_equals_one_by_one():
    """The batched call gives the same sets as one call per pair."""
    pairs = [ENCOUNTERS[name] for name in ENCOUNTERS]
    batched = forbidden_offsets_many(pairs, SPHERE)
    for (a, b), got in zip(pairs, batched, strict=True):
        np.testing.assert_array_equal(got, forbidden_offsets(a, b, SPHERE))


def test_union_of_intervals_merges_overlaps_and_tiny_gaps():
    """Overlapping, touching and almost-touching intervals are merged."""
    merged = union_of_intervals(np.array([[5, 6], [0, 1], [0.5, 2], [2 + 1e-8, 3], [4, 4]]))
    np.testing.assert_allclose(merged, [[0, 3], [4, 4], [5, 6]])


def test_rules_must_be_conflict_rules():
    """Passing something else than ConflictRules is an input error."""
    a, b = ENCOUNTERS["crossing"]
    with pytest.raises(InputError, match="ConflictRules"):
        forbidden_offsets(a, b, {"separation_m": 20})


def test_cache_computes_each_pair_once_and_uses_symmetry():
    """The cache computes (a, b) once, serves (b, a) from it, and keys on the rules."""
    legs = {"ab": ENCOUNTERS["turns"][0], "cd": ENCOUNTERS["turns"][1]}
    fetched = []

    def leg(key):
        fetched.append(key)
        return legs[key]

    cache = ForbiddenOffsetCache(leg)
    first = cache.offsets("ab", "cd", SPHERE)
    np.testing.assert_array_equal(first, forbidden_offsets(legs["ab"], legs["cd"], SPHERE))
    assert cache.misses == 1
    again = cache.offsets("ab", "cd", ConflictRules(separation_m=20.0, dt_s=5.0))
    assert again is first and cache.misses == 1
    back = cache.offsets("cd", "ab", SPHERE)
    assert cache.misses == 1
    np.testing.assert_allclose(back, forbidden_offsets(legs["cd"], legs["ab"], SPHERE),
                               atol=1e-7)
    wider = cache.offsets("ab", "cd", ConflictRules(separation_m=40.0))
    assert cache.misses == 2
    assert wider[0, 0] < first[0, 0]
    batch = cache.offsets_many([("cd", "ab"), ("ab", "cd"), ("cd", "cd")], CYLINDER)
    assert cache.misses == 4
    np.testing.assert_allclose(batch[0], reversed_offsets(batch[1]))
    assert sorted(set(fetched)) == ["ab", "cd"] and len(fetched) == 2
