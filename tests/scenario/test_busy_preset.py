"""The busy-virtual preset: its size and rules, and the CLI offers it."""

from __future__ import annotations

from mctp.cli import main
from mctp.scenario.definition import load_scenario
from mctp.scenario.presets import SCENARIO_PRESETS, scenario_preset


def test_busy_virtual_preset(tmp_path):
    """200 tasks, 20 stations, 50 m separation, a 10 s buffer; written and read back."""
    assert "busy-virtual" in SCENARIO_PRESETS
    path = tmp_path / "busy.toml"
    assert main(["scenario", "generate", "--preset", "busy-virtual", "-o", str(path)]) == 0
    scenario = load_scenario(path)
    assert (len(scenario.tasks), len(scenario.stations)) == (200, 20)
    assert scenario.conflicts.separation_m == 50.0
    assert scenario.conflicts.time_buffer_s == 10.0
    assert scenario.tasks == scenario_preset("busy-virtual").tasks  # seeded: reproducible
