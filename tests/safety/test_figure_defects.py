"""The figure defects a new user hit: stacked height-axis labels and unlabelled tasks."""

from __future__ import annotations

import pytest

from mctp.figures.plan_3d import plan_3d_figure
from mctp.figures.plan_map import TASK_LABELS_MAX, plan_map_figure, show_task_labels
from mctp.plans.plan_file import read_plan_file as load_schedule
from tests.safety.conftest import tiny_scenario


def _label_boxes(fig, axis):
    """Window boxes of the tick labels the renderer draws on ``axis``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    lo, hi = sorted(axis.get_view_interval())
    boxes = []
    for tick in axis.get_major_ticks():
        label = tick.label1
        if label.get_visible() and label.get_text() and lo <= tick.get_loc() <= hi:
            boxes.append(label.get_window_extent(renderer))
    return boxes


def _overlaps(boxes) -> int:
    return sum(a.overlaps(b) for k, a in enumerate(boxes) for b in boxes[k + 1:])


@pytest.mark.parametrize("heights_scale", [0.1, 6.0], ids=["flat", "tall"])
@pytest.mark.parametrize("z_exaggeration", [1.0, 2.5], ids=["to-scale", "exaggerated"])
def test_3d_tick_labels_do_not_overlap(tiny, heights_scale, z_exaggeration):
    """A flat (3-7 m) and a tall (180-420 m) city, height to scale or not: on every axis
    at least two tick labels and none overlapping."""
    _, folder = tiny
    scenario = tiny_scenario(heights_scale=heights_scale)
    fig = plan_3d_figure(scenario, load_schedule(folder / "plan.json"),
                         z_exaggeration=z_exaggeration)
    ax = fig.axes[0]
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        boxes = _label_boxes(fig, axis)
        assert len(boxes) >= 2
        assert _overlaps(boxes) == 0


def test_default_ticks_did_overlap(tiny):
    """The defect is real: matplotlib's default z ticks on the flat city, to scale, stack."""
    from matplotlib.ticker import AutoLocator

    _, folder = tiny
    fig = plan_3d_figure(tiny_scenario(heights_scale=0.1), load_schedule(folder / "plan.json"),
                         z_exaggeration=1.0)
    ax = fig.axes[0]
    ax.zaxis.set_major_locator(AutoLocator())
    assert _overlaps(_label_boxes(fig, ax.zaxis)) > 0


def _texts(fig) -> set[str]:
    return {t.get_text() for ax in fig.axes for t in ax.texts}


def test_task_labels_on_maps(tiny):
    """Task ids are written on both maps by default for a small plan, not when asked off."""
    _, folder = tiny
    plan = load_schedule(folder / "plan.json")
    ids = {t.id for t in tiny_scenario().tasks}
    for make in (plan_map_figure, plan_3d_figure):
        assert ids <= _texts(make(tiny_scenario(), plan))
        assert not ids & _texts(make(tiny_scenario(), plan, task_labels=False))
    assert show_task_labels(None, TASK_LABELS_MAX) and not show_task_labels(
        None, TASK_LABELS_MAX + 1) and show_task_labels(True, 10 * TASK_LABELS_MAX)


def test_task_labels_option(capsys, tiny, tmp_path):
    """`mctp plot --no-task-labels` and `--task-labels` are accepted."""
    from mctp.cli import main

    _, folder = tiny
    for flag in ("--task-labels", "--no-task-labels"):
        code = main(["plot", str(folder / "plan.json"), "--scenario",
                     str(folder / "scenario.toml"), "--kind", "map", flag,
                     "-o", str(tmp_path / "m.png")])
        assert code == 0, capsys.readouterr().err
