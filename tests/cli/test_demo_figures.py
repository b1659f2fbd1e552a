"""The demo draws its 3D figure in a forked process (mctp.cli.demo_job._in_background)."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

from mctp.cli.demo_job import _in_background


def test_a_figure_drawn_in_a_child_is_written_and_its_path_returned(tmp_path):
    def draw(path):
        Path(path).write_text(mp.current_process().name)
        return Path(path)

    done = _in_background(draw, tmp_path / "a.txt")
    assert done() == tmp_path / "a.txt"
    assert (tmp_path / "a.txt").read_text() != mp.current_process().name  # by the child


def test_a_failed_child_is_drawn_again_here(tmp_path):
    here = []

    def draw(path):
        if mp.current_process().name != "MainProcess":
            raise RuntimeError("the child fails")
        here.append(path)
        return Path(path)

    assert _in_background(draw, tmp_path / "b.txt")() == tmp_path / "b.txt"
    assert here == [tmp_path / "b.txt"]
