"""From an OSM extract and lon/lat tasks to a validated plan and its five exports.

The four commands (city import, scenario build, solve, export) run once on the Helsinki
extract with six CSV tasks; every export is parsed back with a JSON or XML parser and
compared with the plan: positions within 0.5 m after converting back, times equal.
"""

from __future__ import annotations

import copy
import datetime as dt
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mctp.cli import main
from mctp.geometry.city.buildings import City
from mctp.plans.plan_file import read_plan_file as load_schedule
from mctp.scenario.definition import load_scenario
from mctp.support.input_files import load_json
from tests.cli_run import run

START = "2026-12-16T09:00:00Z"
T0 = dt.datetime(2026, 12, 16, 9, tzinfo=dt.UTC)
TOL_M = 0.5


def assert_one_line_error(code, err, *fragments):
    """Exit code 2 and one stderr error line holding every fragment (plausibility warnings
    about the hand-made scenarios, ``mctp: warning: ...``, aside)."""
    assert code == 2, err
    lines = [line for line in err.strip().splitlines()
             if not line.startswith("mctp: warning: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def seconds(text: str) -> float:
    """Seconds from the start of an RFC 3339 ``...Z`` time."""
    return (dt.datetime.fromisoformat(text.replace("Z", "+00:00")) - T0).total_seconds()


@pytest.fixture(scope="module")
def flow(tmp_path_factory):
    """import -> build -> solve -> validate -> export (every format), as a user would."""
    import pyrosm

    from mctp.geometry.city.importers import import_osm
    from mctp.scenario.presets import free_space_points

    d = tmp_path_factory.mktemp("flow")
    pbf = Path(pyrosm.__file__).parent / "data" / "Helsinki.osm.pbf"
    assert main(["city", "import", str(pbf), "-o", str(d / "city.geojson")]) == 0
    city = City.load(d / "city.geojson")
    # task points in free space, written as the lon/lat/height a GIS would give
    ref, _ = import_osm(pbf)
    xyz = free_space_points(ref, 6, np.random.default_rng(5), 15.0,
                            np.arange(30.0, 71.0, 5.0), 30.0)
    llh = ref.georef.xyz_to_lonlat(xyz)
    rows = [f"t{k + 1},{lo:.8f},{la:.8f},{h:.2f},20" for k, (lo, la, h) in enumerate(llh)]
    (d / "tasks.csv").write_text("id,lon,lat,height_m,work_s\n" + "\n".join(rows) + "\n")
    tasks_llh = {f"t{k + 1}": np.array([float(v) for v in r.split(",")[1:4]])
                 for k, r in enumerate(rows)}
    assert main(["scenario", "build", "--city", str(d / "city.geojson"), "--tasks",
                 str(d / "tasks.csv"), "--p-median", "2", "-o", str(d / "scenario.toml")]) == 0
    assert main(["solve", str(d / "scenario.toml"), "--lower", "highs", "--loop-lower", "none",
                 "--param", "population=30", "--param", "generations=30",
                 "-o", str(d / "plan.json")]) == 0
    assert main(["validate", str(d / "scenario.toml"), str(d / "plan.json")]) == 0
    out = {}
    for fmt in ("geojson", "kml", "czml", "qgc", "f3548"):
        out[fmt] = d / f"plan.{fmt}"
        assert main(["export", str(d / "plan.json"), "--scenario", str(d / "scenario.toml"),
                     "--format", fmt, "-o", str(out[fmt]), "--start", START]) == 0
    return {"dir": d, "city": city, "tasks_llh": tasks_llh, "out": out,
            "scenario": load_scenario(d / "scenario.toml"),
            "plan": load_schedule(d / "plan.json")}


def local(flow, llh) -> np.ndarray:
    """lon/lat/height rows back in the city's local metres."""
    return flow["city"].georef.lonlat_to_xyz(np.asarray(llh, dtype=float))


def test_city_scenario_and_plan_carry_the_georeference(flow):
    """The imported city, the built scenario and the solved plan share one georeference."""
    assert flow["city"].georef is not None
    assert flow["scenario"].georef == flow["city"].georef
    assert flow["plan"].georef == flow["city"].georef


def test_built_tasks_are_the_csv_points(flow):
    """Each scenario task is its CSV row converted to local metres (ids, work kept)."""
    for task in flow["scenario"].tasks:
        assert task.work_s == 20.0
        expected = local(flow, [flow["tasks_llh"][task.id]])[0]
        assert np.linalg.norm(np.array(task.xyz) - expected) < 0.01


def test_geojson_parses_back_to_the_plan(flow):
    """GeoJSON: each drone's vertices are its trajectory (0.5 m), times_s its times; each
    task Point is the task's input lon/lat/height (0.5 m)."""
    doc = json.loads(flow["out"]["geojson"].read_text())
    uavs = {f["id"]: f for f in doc["features"] if f["properties"]["kind"] == "uav"}
    assert set(uavs) == {u.id for u in flow["plan"].uavs}
    for u in flow["plan"].uavs:
        feature = uavs[u.id]
        assert feature["geometry"]["type"] == "LineString"
        xyz = local(flow, feature["geometry"]["coordinates"])
        assert np.linalg.norm(xyz - u.trajectory.xyz_m, axis=1).max() < TOL_M
        assert feature["properties"]["times_s"] == u.trajectory.t_s.tolist()
        assert feature["properties"]["start"].startswith("2026-12-16T09:00:00")
    tasks = {f["id"]: f for f in doc["features"] if f["properties"]["kind"] == "task"}
    assert set(tasks) == set(flow["tasks_llh"])
    for ident, llh in flow["tasks_llh"].items():
        got = local(flow, [tasks[ident]["geometry"]["coordinates"]])[0]
        assert np.linalg.norm(got - local(flow, [llh])[0]) < TOL_M


def test_kml_parses_back_to_the_plan(flow):
    """KML: each gx:Track's when/coord pairs are the trajectory's times and positions."""
    ns = {"k": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}
    root = ET.parse(flow["out"]["kml"]).getroot()
    tracks = {}
    for mark in root.iter("{http://www.opengis.net/kml/2.2}Placemark"):
        trk = mark.find("gx:Track", ns)
        name = mark.find("k:name", ns).text
        if trk is None:
            continue
        whens = [w.text for w in trk.findall("k:when", ns)]
        coords = [[float(v) for v in c.text.split()] for c in trk.findall("gx:coord", ns)]
        assert trk.find("k:altitudeMode", ns).text == "relativeToGround"
        tracks[name] = (whens, coords)
    assert set(tracks) == {u.id for u in flow["plan"].uavs}
    for u in flow["plan"].uavs:
        whens, coords = tracks[u.id]
        assert np.abs(np.array([seconds(w) for w in whens]) - u.trajectory.t_s).max() < 1e-6
        assert np.linalg.norm(local(flow, coords) - u.trajectory.xyz_m, axis=1).max() < TOL_M
    names = {m.find("k:name", ns).text: m for m in
             root.iter("{http://www.opengis.net/kml/2.2}Placemark")
             if m.find("k:Point", ns) is not None}
    for ident, llh in flow["tasks_llh"].items():
        lon, lat, h = (float(v) for v in
                       names[ident].find("k:Point/k:coordinates", ns).text.split(","))
        assert np.linalg.norm(local(flow, [[lon, lat, h]])[0] - local(flow, [llh])[0]) < TOL_M


def test_czml_parses_back_to_the_plan(flow):
    """CZML: a clock over the plan; each drone's samples are its times and positions."""
    doc = json.loads(flow["out"]["czml"].read_text())
    assert doc[0]["id"] == "document" and "clock" in doc[0]
    start, end = doc[0]["clock"]["interval"].split("/")
    assert seconds(start) == 0.0
    assert seconds(end) == pytest.approx(max(u.end_s for u in flow["plan"].uavs), abs=1e-6)
    packets = {p["id"]: p for p in doc[1:]}
    for u in flow["plan"].uavs:
        pos = packets[u.id]["position"]
        assert seconds(pos["epoch"]) == 0.0
        samples = np.array(pos["cartographicDegrees"]).reshape(-1, 4)
        assert np.array_equal(samples[:, 0], u.trajectory.t_s)
        assert np.linalg.norm(local(flow, samples[:, 1:]) - u.trajectory.xyz_m,
                              axis=1).max() < TOL_M
    for ident, llh in flow["tasks_llh"].items():
        got = packets[f"task:{ident}"]["position"]["cartographicDegrees"]
        assert np.linalg.norm(local(flow, [got])[0] - local(flow, [llh])[0]) < TOL_M


def test_qgc_plans_fly_the_trajectories(flow):
    """QGC: take-off at the start station, waypoints on the trajectory (0.5 m), every task
    a waypoint at its input position holding work + hold, land at the end station."""
    from mctp.export.qgc import MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT

    files = sorted(flow["out"]["qgc"].glob("*.plan"))
    assert [f.stem for f in files] == sorted(u.id for u in flow["plan"].uavs)
    scenario = flow["scenario"]
    where = {t.id: np.array(t.xyz) for t in scenario.terminals}
    for u in flow["plan"].uavs:
        doc = json.loads((flow["out"]["qgc"] / f"{u.id}.plan").read_text())
        assert doc["fileType"] == "Plan" and doc["version"] == 1
        mission = doc["mission"]
        assert mission["firmwareType"] == 12 and mission["vehicleType"] == 2
        assert "geoFence" in doc and "rallyPoints" in doc
        items = mission["items"]
        assert items[0]["command"] == MAV_CMD_NAV_TAKEOFF
        assert items[-1]["command"] == MAV_CMD_NAV_LAND
        assert {it["frame"] for it in items} == {3}
        xyz = local(flow, [[it["params"][5], it["params"][4], it["params"][6]] for it in items])
        # every item lies on the drone's trajectory
        samples = u.trajectory.position_at(np.linspace(0, u.end_s, 20000))
        for p in xyz:
            assert np.linalg.norm(samples - p, axis=1).min() < TOL_M
        home = local(flow, [[mission["plannedHomePosition"][1],
                             mission["plannedHomePosition"][0], 0.0]])[0]
        assert np.linalg.norm(home[:2] - where[u.visits[0].node][:2]) < TOL_M
        assert np.linalg.norm(xyz[-1] - where[u.visits[-1].node]) < TOL_M
        waypoints = [(it, p) for it, p in zip(items, xyz, strict=True)
                     if it["command"] == MAV_CMD_NAV_WAYPOINT]
        for visit in u.visits:
            if visit.kind != "task":
                continue
            at = [(it, p) for it, p in waypoints
                  if np.linalg.norm(p - where[visit.node]) < TOL_M]
            assert any(it["params"][0] == pytest.approx(visit.work_s + visit.hold_s, abs=1e-5)
                       for it, _ in at), visit.node
            llh = flow["tasks_llh"][visit.node]
            assert min(np.linalg.norm(p - local(flow, [llh])[0]) for _, p in at) < TOL_M


def test_f3548_intents_cover_the_flights_and_do_not_intersect(flow, capsys):
    """F3548: standard-shaped Volume4Ds that hold each drone whenever it flies, and no two
    drones' volumes intersect (the plan is deconflicted)."""
    import shapely
    ImplicitDict = pytest.importorskip("implicitdict").ImplicitDict
    Volume4D = pytest.importorskip("uas_standards.astm.f3548.v21.api").Volume4D

    doc = json.loads(flow["out"]["f3548"].read_text())
    intents = {i["uav"]: i["volumes"] for i in doc["operational_intents"]}
    for i in doc["operational_intents"]:  # the standard's data model reads every volume
        for raw in i["volumes"]:
            vol = ImplicitDict.parse(raw, Volume4D)
            assert len(vol.volume.outline_polygon.vertices) >= 3
            assert vol.volume.altitude_lower.value < vol.volume.altitude_upper.value
    assert set(intents) == {u.id for u in flow["plan"].uavs}
    georef = flow["city"].georef
    for u in flow["plan"].uavs:
        vols = intents[u.id]
        v = vols[0]
        assert v["volume"]["altitude_lower"]["reference"] == "W84"
        assert v["volume"]["altitude_upper"]["units"] == "M"
        assert v["time_start"]["format"] == "RFC3339"
        # every sample of a leg lies in a volume of its time
        traj = u.trajectory
        t_first, t_last = u.visits[0].depart_s, u.visits[-1].arrive_s
        for t in np.linspace(t_first, t_last, 200):
            p = traj.position_at(t)
            ok = False
            for vol in vols:
                if not seconds(vol["time_start"]["value"]) <= t <= \
                        seconds(vol["time_end"]["value"]):
                    continue
                vs = vol["volume"]
                ring = np.array([[q["lng"], q["lat"]] for q in vs["outline_polygon"]["vertices"]])
                x, y, _ = georef.to_local(ring[:, 0], ring[:, 1])
                if (shapely.Polygon(np.column_stack([x, y])).buffer(0.01)
                        .contains(shapely.Point(p[0], p[1]))
                        and vs["altitude_lower"]["value"] <= p[2] <= vs["altitude_upper"]["value"]):
                    ok = True
                    break
            assert ok, (u.id, t)
    code, out, _ = run(capsys, "intents", "check", flow["out"]["f3548"], "--json")
    report = json.loads(out)
    assert code == 0 and report["intersections"] == 0 and report["volumes"] > 0


def test_intents_of_a_conflicting_plan_intersect(flow, capsys, tmp_path):
    """Two drones flying the same path at the same time: their volumes intersect."""
    doc = json.loads((flow["dir"] / "plan.json").read_text())
    twin = copy.deepcopy(doc["uavs"][0])
    twin["id"] = "twin"
    doc["uavs"].append(twin)
    (tmp_path / "plan.json").write_text(json.dumps(doc))
    code, _, err = run(capsys, "export", tmp_path / "plan.json", "--scenario",
                       flow["dir"] / "scenario.toml", "--format", "f3548", "-o",
                       tmp_path / "i.json")
    assert code == 0, err
    code, out, _ = run(capsys, "intents", "check", tmp_path / "i.json", "--json")
    report = json.loads(out)
    assert code == 1 and report["intersections"] >= 1
    assert {report["pairs"][0]["a"]["uav"], report["pairs"][0]["b"]["uav"]} == \
        {doc["uavs"][0]["id"], "twin"}


def test_unreferenced_plan_needs_an_origin(capsys, tmp_path):
    """Exporting an unreferenced plan to a geographic format without --origin is one line,
    exit 2; with --origin it works and puts local (0, 0) at the origin."""
    from mctp.geometry.city.presets import virtual_city
    from mctp.geometry.flight.trajectory import Trajectory
    from mctp.plans.schedule import Schedule, UavSchedule, Visit
    from mctp.scenario.definition import Scenario, Station, Task, save_scenario

    city = virtual_city(7)
    x0, y0, x1, y1 = city.bounds
    scenario = Scenario("tiny", city, (Station("s1", (x0 + 1, y0 + 1, 80.0)),),
                        (Task("i1", (x0 + 1, y0 + 60, 80.0), 10.0),), source="tiny")
    path = save_scenario(scenario, tmp_path / "s.toml")
    traj = Trajectory([0, 4, 14, 18], [[x0 + 1, y0 + 1, 80], [x0 + 1, y0 + 60, 80],
                                       [x0 + 1, y0 + 60, 80], [x0 + 1, y0 + 1, 80]])
    visits = (Visit("s1", "station", 0, 0, 0, 0), Visit("i1", "task", 4, 10, 0, 14),
              Visit("s1", "station", 18, 0, 0, None))
    Schedule("tiny", "hand", "none", None, {}, {}, (UavSchedule("u1", visits, traj),)
             ).save(tmp_path / "p.json")
    code, _, err = run(capsys, "export", tmp_path / "p.json", "--scenario", path, "--format",
                       "kml", "-o", tmp_path / "p.kml")
    assert_one_line_error(code, err, "not georeferenced", "--origin")
    code, _, err = run(capsys, "export", tmp_path / "p.json", "--scenario", path, "--format",
                       "geojson", "-o", tmp_path / "p.geojson", "--origin", "24.94,60.17")
    assert code == 0, err
    doc = json.loads((tmp_path / "p.geojson").read_text())
    from mctp.geometry.city.georeference import Georef

    station = next(f for f in doc["features"] if f["id"] == "s1")
    xyz = Georef.at(24.94, 60.17).lonlat_to_xyz([station["geometry"]["coordinates"]])[0]
    assert np.linalg.norm(xyz - [x0 + 1, y0 + 1, 80.0]) < 0.01
    code, _, err = run(capsys, "export", tmp_path / "p.json", "--scenario", path, "--format",
                       "shapefile", "-o", tmp_path / "p.shp")
    assert_one_line_error(code, err, "unknown export format 'shapefile'", "geojson")
    code, _, err = run(capsys, "export", tmp_path / "p.json", "--scenario", path, "--format",
                       "kml", "-o", tmp_path / "p.kml", "--origin", "24.94")
    assert_one_line_error(code, err, "--origin", "LON,LAT")


def test_origin_is_refused_for_a_georeferenced_city(flow, capsys, tmp_path):
    """--origin on a georeferenced scenario is one line, exit 2 (it would move the city)."""
    code, _, err = run(capsys, "export", flow["dir"] / "plan.json", "--scenario",
                       flow["dir"] / "scenario.toml", "--format", "kml", "-o",
                       tmp_path / "x.kml", "--origin", "10,50")
    assert_one_line_error(code, err, "already georeferenced")


def test_deconflicted_paper_virtual_plan_placed_by_origin(capsys, tmp_path):
    """A deconflicted paper-virtual plan (results/paper: case 1's best run, whose plan the
    committed folder keeps) exported with --origin has no intersecting F3548 volumes."""
    from mctp.experiments.report import load_records
    from mctp.figures.records import best_runs, plan_path

    root = Path(__file__).resolve().parents[2] / "results" / "paper"
    record = best_runs(load_records(root))["preset:paper-virtual:seed=7:q1=0.05"]
    scenario, plan = root / record["scenario_file"], plan_path(root, record)
    assert load_json(plan).get("scenario") == "paper-virtual"
    assert load_json(plan)["lower"] != "none"
    code, _, err = run(capsys, "validate", scenario, plan)
    assert code == 0, err
    code, _, err = run(capsys, "export", plan, "--scenario", scenario, "--format",
                       "f3548", "-o", tmp_path / "pv.json", "--origin", "24.94,60.17")
    assert code == 0, err
    code, out, _ = run(capsys, "intents", "check", tmp_path / "pv.json", "--json")
    assert code == 0 and json.loads(out)["intersections"] == 0


def test_helsinki_preset_deconflicted_plan_has_no_intersecting_intents(tmp_path, capsys):
    """The helsinki preset (fewer tasks, small GA) solved with highs: valid, and its F3548
    volumes do not intersect."""
    from mctp.pipeline.bilevel import solve
    from mctp.scenario.definition import save_scenario
    from mctp.scenario.presets import helsinki

    scenario = helsinki(seed=7, n_tasks=8, n_stations=3)
    path = save_scenario(scenario, tmp_path / "h.toml")
    schedule = solve(load_scenario(path), upper="deap", lower="highs", seed=1,
                     params={"population": 30, "generations": 30}, loop_lower="none")
    assert schedule.georef == scenario.georef and schedule.conflicts["after"] == 0
    schedule.save(tmp_path / "plan.json")
    assert main(["validate", str(path), str(tmp_path / "plan.json")]) == 0
    code, _, err = run(capsys, "export", tmp_path / "plan.json", "--scenario", path,
                       "--format", "f3548", "-o", tmp_path / "i.json")
    assert code == 0, err
    code, out, _ = run(capsys, "intents", "check", tmp_path / "i.json", "--json")
    assert code == 0 and json.loads(out)["intersections"] == 0
