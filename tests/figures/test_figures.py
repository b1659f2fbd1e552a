"""Each figure renders to PNG and SVG from real plans and records, and draws what it should."""

from __future__ import annotations

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.figures import (
    plot_city_map,
    plot_convergence,
    plot_plan_3d,
    plot_plan_map,
    plot_solver_comparison,
    plot_state_time,
    schedule_without_holds,
    state_time_figure,
)
from mctp.figures.plan_3d import prism_faces
from mctp.geometry.conflicts.offsets import conflict_report
from mctp.plans.schedule import timelines

#: Smallest sizes (bytes) of a figure that shows something.
MIN_PNG, MIN_SVG = 20_000, 30_000


def assert_rendered(path, minimum):
    """The file exists and is not a near-empty canvas."""
    assert path.is_file()
    assert path.stat().st_size > minimum, (path, path.stat().st_size)


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_plan_figures(tmp_path, conflicted_run, suffix):
    """The 3D plan, the plan map and the city map render in both formats."""
    scenario, schedule = conflicted_run
    minimum = MIN_PNG if suffix == ".png" else MIN_SVG
    assert_rendered(plot_plan_3d(scenario, schedule, tmp_path / f"p3d{suffix}"), minimum)
    assert_rendered(plot_plan_map(scenario, schedule, tmp_path / f"map{suffix}"), minimum)
    assert_rendered(plot_city_map(scenario.city, tmp_path / f"city{suffix}", scenario.stations,
                                  scenario.tasks), minimum)


def test_prism_faces(virtual_scenario):
    """Every building gives a roof at its height and one wall per footprint edge."""
    city = virtual_scenario.city
    faces = prism_faces(city)
    edges = sum(len(p.exterior.coords) - 1 for p in city.footprints)
    assert len(faces) == len(city) + edges
    assert max(f[:, 2].max() for f in faces) == pytest.approx(city.heights_m.max())


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_state_time_before_after(tmp_path, conflicted_run, suffix):
    """Before and after holding: one bar per drone in each panel, the conflict boxed."""
    scenario, schedule = conflicted_run
    before = schedule_without_holds(schedule)
    fig = state_time_figure(scenario, schedule, before=before)
    axes = fig.axes
    assert len(axes) == 2
    ids = [u.id for u in schedule.uavs]
    for ax in axes:
        assert sorted(t.get_text() for t in ax.get_yticklabels()) == sorted(ids)
        rows = {c.get_gid().split(":")[0] for c in ax.collections if c.get_gid()}
        assert rows == set(ids)
    n_before = schedule.conflicts["before"]
    assert axes[0].get_title(loc="left").startswith(f"before holding: {n_before} conflict")
    assert axes[1].get_title(loc="left").startswith("after holding: 0 conflict")
    assert len(axes[0].patches) == 2 * n_before  # a box on each drone's bar
    minimum = MIN_PNG if suffix == ".png" else MIN_SVG
    assert_rendered(plot_state_time(scenario, schedule, tmp_path / f"st{suffix}",
                                    before=before), minimum)


def test_state_time_one_panel(tmp_path, conflicted_run):
    """One schedule: one panel; given conflicts are drawn as they are."""
    scenario, schedule = conflicted_run
    before = schedule_without_holds(schedule)
    report = conflict_report(timelines(before), scenario.conflicts)
    fig = state_time_figure(scenario, before, conflicts=report)
    assert len(fig.axes) == 1
    assert len(fig.axes[0].get_yticklabels()) == len(schedule.uavs)
    assert len(fig.axes[0].patches) == 2 * report.count
    assert_rendered(plot_state_time(scenario, before, tmp_path / "one.png"), MIN_PNG)


def test_without_holds_is_the_plan_before_holding(conflicted_run):
    """Holds removed: no hold left, the solver's count of conflicts before, same path."""
    scenario, schedule = conflicted_run
    assert schedule.objective["f4_hold_s"] > 0
    before = schedule_without_holds(schedule)
    assert all(v.hold_s == 0 for u in before.uavs for v in u.visits)
    report = conflict_report(timelines(before), scenario.conflicts)
    assert report.count == schedule.conflicts["before"] > 0
    for a, b in zip(schedule.uavs, before.uavs, strict=True):
        held = sum(v.hold_s for v in a.visits)
        assert b.end_s == pytest.approx(a.end_s - held)
        assert b.trajectory.length_m == pytest.approx(a.trajectory.length_m)
        assert b.trajectory.end_s == pytest.approx(a.trajectory.end_s - held)
        for v in b.visits[1:]:  # each arrival sits where the trajectory reaches the node
            pos = b.trajectory.position_at(v.arrive_s)
            ref = a.trajectory.position_at(next(w.arrive_s for w in a.visits
                                                if w.node == v.node))
            np.testing.assert_allclose(pos, ref, atol=1e-6)


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_convergence(tmp_path, records, suffix):
    """Convergence curves of every ok run, from the records' histories."""
    ok = [r for r in records if r["status"] == "ok"]
    path = plot_convergence([r["history"] for r in ok], tmp_path / f"conv{suffix}",
                            [r["run_id"] for r in ok])
    assert_rendered(path, MIN_PNG if suffix == ".png" else MIN_SVG)


def test_convergence_checks_labels(tmp_path):
    """Labels must match the histories one to one."""
    with pytest.raises(InputError, match="labels"):
        plot_convergence([[[0.0, 0, 1.0]]], tmp_path / "c.png", ["a", "b"])


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_solver_comparison(tmp_path, records, suffix):
    """F and runtime boxes per solver pair and case; the failed run is counted, not drawn."""
    from mctp.figures.comparison import solver_comparison_figure

    fig = solver_comparison_figure(records)
    assert len(fig.axes) == 4  # F and runtime x two cases
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert any("1 failed" in label for label in labels)
    path = plot_solver_comparison(records, tmp_path / f"cmp{suffix}")
    assert_rendered(path, MIN_PNG // 2 if suffix == ".png" else MIN_SVG // 2)


def test_unknown_suffix(tmp_path, conflicted_run):
    """A figure file must end in .png, .svg or .pdf."""
    scenario, schedule = conflicted_run
    with pytest.raises(InputError, match="must end in"):
        plot_plan_map(scenario, schedule, tmp_path / "map.jpeg")


def test_without_holds_matches_a_schedule_built_without(virtual_scenario, virtual_flight_data):
    """Holds taken out of a built schedule give the schedule built without them, exactly."""
    from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute
    from mctp.plans.schedule import build_schedule

    problem = AllocationProblem.from_flight_data(virtual_scenario, virtual_flight_data)
    m = problem.n_stations
    plan = AllocationPlan((UavRoute(0, (m, m + 1, m + 2), 0),
                           UavRoute(1, (m + 3, 1, m + 4), 2)))  # a recharge at station 1
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    holds = {(0, -1): 20.0, (0, 1): 5.0, (1, 0): 7.5, (1, 1): 3.0}
    held = build_schedule(problem, plan, virtual_flight_data.leg, xyz, holds_s=holds)
    plain = build_schedule(problem, plan, virtual_flight_data.leg, xyz)
    rebuilt = schedule_without_holds(held)
    for a, b in zip(plain.uavs, rebuilt.uavs, strict=True):
        assert [v.node for v in a.visits] == [v.node for v in b.visits]
        for va, vb in zip(a.visits, b.visits, strict=True):
            assert (vb.arrive_s, vb.work_s, vb.hold_s) == pytest.approx(
                (va.arrive_s, va.work_s, 0.0), abs=1e-9)
            assert (vb.depart_s is None) == (va.depart_s is None)
            if va.depart_s is not None:
                assert vb.depart_s == pytest.approx(va.depart_s, abs=1e-9)
        t = np.linspace(0.0, a.end_s, 2001)
        np.testing.assert_allclose(b.trajectory.position_at(t), a.trajectory.position_at(t),
                                   atol=1e-6)


def test_prism_mesh(virtual_scenario):
    """The HTML view's mesh: valid indices, roofs covering every footprint once."""
    from mctp.figures.plan_html import prism_mesh

    city = virtual_scenario.city
    xyz, tri = prism_mesh(city)
    assert tri.min() >= 0 and tri.max() < len(xyz)
    corners = xyz[tri]
    roofs = corners[(corners[:, :, 2] > 0).all(axis=1) & (np.ptp(corners[:, :, 2], axis=1)
                                                          == 0)]
    u, v = roofs[:, 1, :2] - roofs[:, 0, :2], roofs[:, 2, :2] - roofs[:, 0, :2]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    assert area.sum() == pytest.approx(sum(p.area for p in city.footprints))


def test_plan_3d_html(tmp_path, conflicted_run):
    """The interactive page holds the buildings, a trace per drone, tasks and stations."""
    pytest.importorskip("plotly")
    from mctp.figures import plan_3d_html

    scenario, schedule = conflicted_run
    path = plan_3d_html(scenario, schedule, tmp_path / "plan.html", include_plotlyjs="cdn")
    text = path.read_text(encoding="utf-8")
    for uav in schedule.uavs:
        assert f'"name":"{uav.id} (' in text
    for name in ("buildings", "tasks", "stations"):
        assert f'"name":"{name} (' in text
    with pytest.raises(InputError, match=".html"):
        plan_3d_html(scenario, schedule, tmp_path / "plan.png")
