"""The F3548 volumes' bulk steps against one-at-a-time references, and the intents check's
errors on bad vertices.

The references are the straightforward per-window and per-pair forms of the same rules
(one stretch cut and buffered at a time; one pair's instants interpolated at a time): the
bulk code must give exactly the same outlines, altitudes and answers.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from mctp.errors import InputError
from mctp.export.f3548 import QUAD_SEGS, TRACK_TOLERANCE_M, Flights, make_volumes, meet_at_once
from mctp.export.intents_check import check_intents

A, B = 9.5, 4.5


def random_flights(rng, n_uavs=4, n=40) -> Flights:
    """Tracks with increasing (sometimes repeated) times and wandering positions, and
    four straight ones sampled every second, with jitter about the simplification
    tolerance."""
    ts, xyzs = [], []
    for _ in range(n_uavs):
        dt_s = rng.uniform(0.2, 3.0, n - 1)
        dt_s[rng.random(n - 1) < 0.1] = 0.0  # a repeated time, as a zero hover gives
        ts.append(np.concatenate([[0.0], np.cumsum(dt_s)]))
        steps = rng.normal(0, 6, (n, 3)) * [1, 1, 0.3]
        steps[rng.random(n) < 0.2] = 0.0  # hovers
        xyzs.append(np.cumsum(steps, axis=0) + [0, 0, 40])
    for jitter in (0.0, 0.02, 0.04, 0.2):  # straight legs, off the line by up to jitter
        ts.append(np.arange(n, dtype=float))
        xyz = np.linspace([0, 0, 30], [300, 100, 50], n)
        xyz[1:-1, :2] += rng.uniform(-jitter, jitter, (n - 2, 2))
        xyzs.append(xyz)
    sizes = [len(t) for t in ts]
    return Flights(np.concatenate(ts), np.vstack(xyzs),
                   np.concatenate([[0], np.cumsum(sizes)]).astype(int))


def random_windows(rng, flights: Flights, n: int):
    """``n`` windows ``(uav, t0, t1)`` inside the drones' timelines, some within one
    sample interval, some at a sample time."""
    n_uavs = len(flights.start) - 1
    uav = rng.integers(0, n_uavs, n)
    t0, t1 = np.empty(n), np.empty(n)
    for k, u in enumerate(uav):
        t, _ = flights.track(u)
        a, b = np.sort(rng.uniform(t[0], t[-1], 2))
        if k % 5 == 0:
            a = t[rng.integers(0, len(t) - 1)]
        if k % 7 == 0:
            b = a + 1e-3
        t0[k], t1[k] = a, max(b, a + 1e-6)
    return uav, t0, t1


def reference_volume(flights: Flights, u: int, t0: float, t1: float):
    """One window's outline and altitude bounds, cut and buffered on its own."""
    t, xyz = flights.track(u)
    first = [np.interp(t0, t, xyz[:, c]) for c in range(3)]
    last = [np.interp(t1, t, xyz[:, c]) for c in range(3)]
    lo, hi = np.searchsorted(t, t0, "right"), np.searchsorted(t, t1, "left")
    part = np.vstack([first, xyz[lo:hi], last])
    line = shapely.LineString(part[:, :2])
    outline = shapely.buffer(shapely.simplify(line, TRACK_TOLERANCE_M), A,
                             quad_segs=QUAD_SEGS)
    if outline.is_empty or line.length < 1e-6:
        outline = shapely.buffer(shapely.Point(part[0, :2]), A, quad_segs=QUAD_SEGS)
    return outline, part[:, 2].min() - B, part[:, 2].max() + B


def reference_meet(flights: Flights, u: int, w: int, t0: float, t1: float) -> bool:
    """Whether drones u and w come within 2A / 2B at the window's ends or at a sample of
    either inside it."""
    if t1 <= t0:
        return False
    (ta, xa), (tw, xw) = flights.track(u), flights.track(w)
    times = np.concatenate([[t0, t1], ta[(ta > t0) & (ta < t1)], tw[(tw > t0) & (tw < t1)]])
    d = np.array([np.interp(times, ta, xa[:, c]) - np.interp(times, tw, xw[:, c])
                  for c in range(3)])
    return bool(((d[0] ** 2 + d[1] ** 2 < 4 * A * A) & (np.abs(d[2]) < 2 * B)).any())


def test_bulk_volumes_equal_one_at_a_time():
    """Every outline and altitude bound of the bulk cut equals the window's own."""
    rng = np.random.default_rng(3)
    flights = random_flights(rng)
    uav, t0, t1 = random_windows(rng, flights, 300)
    vols = make_volumes(flights, uav, t0, t1, A, B)
    assert len(vols) == 300
    for k in range(300):
        outline, z0, z1 = reference_volume(flights, int(uav[k]), t0[k], t1[k])
        assert shapely.equals_exact(vols.outline[k], outline, 0.0), k
        assert (vols.z0[k], vols.z1[k]) == (z0, z1)
        assert (vols.uav[k], vols.t0[k], vols.t1[k]) == (uav[k], t0[k], t1[k])


def test_bulk_instant_checks_equal_one_pair_at_a_time():
    """The vectorised instant test agrees with the per-pair one, both answers occurring."""
    rng = np.random.default_rng(8)
    flights = random_flights(rng, n_uavs=3, n=30)
    n = 400
    u, w = rng.integers(0, 3, n), rng.integers(0, 3, n)
    t0 = rng.uniform(0, 40, n)
    t1 = t0 + rng.uniform(-2, 15, n)  # some empty windows
    got = meet_at_once(flights, u, w, t0, t1, A, B)
    want = np.array([reference_meet(flights, int(u[k]), int(w[k]), t0[k], t1[k])
                     for k in range(n)])
    assert (got == want).all()
    assert want.any() and not want.all()


def volume(lat: object = 60.0, lng: object = 24.9) -> dict:
    """A small Volume4D with one vertex's lat/lng as given."""
    alt = {"reference": "W84", "units": "M"}
    return {"volume": {"outline_polygon": {"vertices": [
                {"lat": lat, "lng": lng}, {"lat": 60.0, "lng": 24.9001},
                {"lat": 60.0001, "lng": 24.9}]},
                       "altitude_lower": {"value": 40, **alt},
                       "altitude_upper": {"value": 50, **alt}},
            "time_start": {"value": "2026-12-16T09:00:00Z"},
            "time_end": {"value": "2026-12-16T09:00:10Z"}}


@pytest.mark.parametrize(("bad", "fragment"), [
    ({"lat": "60"}, "operational_intents[1].volumes[1]: lat: must be a number"),
    ({"lng": True}, "operational_intents[1].volumes[1]: lng: must be a number"),
    ({"lat": None}, "operational_intents[1].volumes[1]: lat: must be a number"),
])
def test_a_bad_vertex_is_named(tmp_path, bad, fragment):
    """A vertex that is not two numbers is reported with its drone and volume."""
    doc = {"operational_intents": [{"uav": "a", "volumes": [volume()]},
                                   {"uav": "b", "volumes": [volume(), volume(**bad)]}]}
    (tmp_path / "i.json").write_text(json.dumps(doc))
    with pytest.raises(InputError) as err:
        check_intents(tmp_path / "i.json")
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_a_vertex_without_lng_is_named(tmp_path):
    """A vertex missing a coordinate names its volume."""
    doc = {"operational_intents": [{"uav": "a", "volumes": [volume(), volume()]}]}
    del doc["operational_intents"][0]["volumes"][1]["volume"]["outline_polygon"][
        "vertices"][2]["lng"]
    (tmp_path / "i.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"volumes\[1\]: every vertex must be"):
        check_intents(tmp_path / "i.json")


def test_overlapping_volumes_of_two_drones_are_found(tmp_path):
    """The same volume flown by two drones intersects; a third drone later does not."""
    late = volume()
    late["time_start"]["value"] = "2026-12-16T09:00:10Z"
    late["time_end"]["value"] = "2026-12-16T09:00:20Z"
    doc = {"operational_intents": [{"uav": "a", "volumes": [volume()]},
                                   {"uav": "b", "volumes": [volume()]},
                                   {"uav": "c", "volumes": [late]}]}
    (tmp_path / "i.json").write_text(json.dumps(doc))
    report = check_intents(tmp_path / "i.json")
    assert report.volumes == 3 and [(p["a"]["uav"], p["b"]["uav"]) for p in report.pairs] \
        == [("a", "b")]
    assert report.pairs[0]["overlap_s"] == 10.0


def test_times_with_offsets_and_bad_times(tmp_path):
    """A time with an offset is read as UTC (the same instant as its Z form); an unparsable
    time or an end before the start names its volume; one bad volume alone is caught."""
    shifted = volume()
    shifted["time_start"]["value"] = "2026-12-16T11:00:05+02:00"  # 09:00:05Z
    doc = {"operational_intents": [{"uav": "a", "volumes": [volume()]},
                                   {"uav": "b", "volumes": [shifted]}]}
    (tmp_path / "i.json").write_text(json.dumps(doc))
    report = check_intents(tmp_path / "i.json")
    assert [p["overlap_s"] for p in report.pairs] == [5.0]
    for field, text, fragment in (("time_start", "noon", "volumes[0]: time_start"),
                                  ("time_end", "2026-12-16T08:00:00Z",
                                   "volumes[0]: altitude_upper/time_end")):
        bad = volume()
        bad[field]["value"] = text
        for intents in ([{"uav": "a", "volumes": [volume()]}, {"uav": "b", "volumes": [bad]}],
                        [{"uav": "b", "volumes": [bad]}]):
            (tmp_path / "i.json").write_text(json.dumps({"operational_intents": intents}))
            with pytest.raises(InputError) as err:
                check_intents(tmp_path / "i.json")
            assert fragment in str(err.value), str(err.value)
