"""Scenario sizes from the command line: --tasks / --stations, and the bad ones."""

from __future__ import annotations

import pytest

from mctp.scenario.definition import load_scenario
from tests.cli_run import run as _run


def test_sizes_are_honoured(capsys, tmp_path):
    """paper-virtual with 12 tasks and 3 stations has them, stations on distinct roofs."""
    path = tmp_path / "s.toml"
    code, _, err = _run(capsys, "scenario", "generate", "--preset", "paper-virtual",
                        "--tasks", 12, "--stations", 3, "-o", path)
    assert code == 0, err
    scenario = load_scenario(path)
    assert (len(scenario.tasks), len(scenario.stations)) == (12, 3)
    assert len({s.xyz for s in scenario.stations}) == 3


@pytest.mark.parametrize(("flags", "fragment"), [
    (("--tasks", 0), "--tasks must be a whole number >= 1, got 0"),
    (("--stations", -2), "--stations must be a whole number >= 1, got -2"),
    (("--stations", 68), "--stations 68 is more than the 67 rooftop sites"),
    (("--tasks", 5000), "--tasks 5000 is more than the free space holds"),
])
def test_bad_sizes_are_one_line(capsys, tmp_path, flags, fragment):
    """Sizes the preset cannot make: one line naming the flag, exit 2, nothing written."""
    path = tmp_path / "s.toml"
    code, _, err = _run(capsys, "scenario", "generate", "--preset", "paper-virtual", *flags,
                        "-o", path)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in err, err
    assert not path.exists()
