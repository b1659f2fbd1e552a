"""A tiny scenario (4 buildings in a 1.2 km city, 2 stations, 4 tasks) and a plan for it.

Small enough that its geometry and a GA solve take about a second, and km-sized, so
that the plausibility checks that depend on the city's size apply.
"""

from __future__ import annotations

import shutil

import pytest
from shapely.geometry import box

from mctp.geometry.city.buildings import City
from mctp.scenario.definition import Scenario, Station, Task, save_scenario

#: (x0, y0, x1, y1, height) of the buildings.
BUILDINGS = ((300, 300, 360, 360, 40.0), (700, 300, 780, 380, 55.0),
             (300, 750, 380, 830, 30.0), (800, 800, 860, 870, 70.0))


def tiny_scenario(name: str = "tiny", heights_scale: float = 1.0) -> Scenario:
    """The tiny scenario; stations above two roofs, tasks in free space."""
    city = City.from_footprints([box(*b[:4]) for b in BUILDINGS],
                                [b[4] * heights_scale for b in BUILDINGS],
                                [f"b{k + 1}" for k in range(len(BUILDINGS))],
                                (0.0, 0.0, 1200.0, 1200.0), name="city.geojson")
    stations = (Station("s1", (330.0, 330.0, 40.0 * heights_scale + 6.0)),
                Station("s2", (740.0, 340.0, 55.0 * heights_scale + 6.0)))
    tasks = (Task("i1", (500.0, 500.0, 30.0), 20.0), Task("i2", (600.0, 700.0, 40.0), 20.0),
             Task("i3", (900.0, 500.0, 50.0), 20.0), Task("i4", (450.0, 950.0, 35.0), 20.0))
    return Scenario(name=name, city=city, stations=stations, tasks=tasks, source=name)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """``(scenario, folder)``: the tiny scenario saved as ``folder/scenario.toml`` with its
    city and a solved plan ``folder/plan.json`` (GA + HiGHS)."""
    from mctp.pipeline.bilevel import solve
    from mctp.scenario.definition import load_scenario

    folder = tmp_path_factory.mktemp("tiny")
    save_scenario(tiny_scenario(), folder / "scenario.toml")
    scenario = load_scenario(folder / "scenario.toml")
    schedule = solve(scenario, upper="deap", lower="highs", seed=1,
                     params={"population": 16, "generations": 5})
    schedule.save(folder / "plan.json")
    return scenario, folder


@pytest.fixture
def tiny_copy(tiny, tmp_path):
    """A fresh copy of the tiny folder (scenario, city, plan) to edit."""
    _, folder = tiny
    dst = tmp_path / "copy"
    shutil.copytree(folder, dst)
    return dst


def edit(path, old: str, new: str) -> None:
    """Replace the first ``old`` in the file at ``path`` with ``new`` (which must be there)."""
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
