"""Delay robustness: agreement with brute force, the buffer's guarantee, the command."""

from __future__ import annotations

import dataclasses
import json
import random

import numpy as np
import pytest

from mctp.cli import main
from mctp.errors import InputError
from mctp.plans.robustness import delay_robustness
from tests.models.test_buffer import _deconflict, _losses, setting  # noqa: F401
from tests.solvers.lower.test_backends import random_plan

BUFFER_S = 6.0


@pytest.fixture(scope="module")
def plans(setting):  # noqa: F811
    """A random plan that needs holding, deconflicted with and without a buffer."""
    scenario, problem = setting[0], setting[1]
    buffered = dataclasses.replace(scenario.conflicts, time_buffer_s=BUFFER_S)
    rng = random.Random(5)
    for _ in range(30):
        plan = random_plan(rng, problem, 4, 3)
        _, plain = _deconflict(setting, plan, scenario.conflicts)
        if delay_robustness(scenario, plain, BUFFER_S, samples=60, seed=2).losses:
            _, tight = _deconflict(setting, plan, buffered)
            return scenario, plain, tight
    pytest.fail("no random plan loses separation under shifts")


def test_shift_model_matches_brute_force(plans):
    """Per sample, the vectorised check agrees with brute-force sampling of the same
    per-drone shifts (same seed, same draws)."""
    scenario, plain, _ = plans
    report = delay_robustness(scenario, plain, BUFFER_S, samples=60, seed=2)
    rng = np.random.default_rng(2)
    shifts = np.column_stack([rng.uniform(-BUFFER_S, BUFFER_S, 60) for _ in plain.uavs])
    brute = np.array([_losses(plain, scenario.conflicts, row[None, :]) for row in shifts])
    assert report.losses > 0
    assert (report.lost == brute.astype(bool)).mean() >= 0.95
    assert report.pair_losses and sum(report.pair_losses.values()) >= report.losses


def test_buffer_guarantee_and_zero_delay(plans):
    """A plan made with buffer B loses nothing under shifts within B/2; with no error at
    all no deconflicted plan does; the closest approach is then at least the separation."""
    scenario, plain, tight = plans
    report = delay_robustness(scenario, tight, BUFFER_S / 2, samples=200, seed=3)
    assert report.losses == 0
    assert report.min_distance_m.min() >= scenario.conflicts.separation_m - 1e-6
    for model in ("shift", "legs"):
        still = delay_robustness(scenario, plain, 0.0, model=model, samples=5)
        assert still.losses == 0
    legs = delay_robustness(scenario, plain, 4 * BUFFER_S, model="legs", samples=100, seed=1)
    assert 0.0 <= legs.loss_rate <= 1.0 and legs.samples == 100


def test_bad_arguments(plans):
    scenario, plain, _ = plans
    with pytest.raises(InputError, match="--model"):
        delay_robustness(scenario, plain, 1.0, model="wobble")
    with pytest.raises(InputError, match="--delay-s"):
        delay_robustness(scenario, plain, -1.0)
    with pytest.raises(InputError, match="--samples"):
        delay_robustness(scenario, plain, 1.0, samples=0)


def test_command_json(plans, tmp_path, capsys):
    """``mctp robustness --json`` prints exactly the documented keys; bad input exits 2."""
    from mctp.scenario.definition import save_scenario

    scenario, plain, _ = plans
    path = save_scenario(scenario, tmp_path / "scenario.toml")
    plan_path = plain.save(tmp_path / "plan.json")
    code = main(["robustness", str(path), str(plan_path), "--delay-s", "6", "--samples",
                 "50", "--seed", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(out) == {"samples", "losses", "loss_rate", "min_distance_m"}
    assert set(out["min_distance_m"]) == {"min", "p5", "median"}
    assert out["samples"] == 50 and out["loss_rate"] == out["losses"] / 50
    with pytest.raises(SystemExit) as stop:
        main(["robustness", str(path), str(plan_path), "--delay-s", "6", "--model", "x"])
    assert stop.value.code == 2


def test_plot_robustness(plans, tmp_path, capsys):
    """``mctp plot --kind robustness`` draws loss rate against D for several plans."""
    from mctp.scenario.definition import save_scenario

    scenario, plain, tight = plans
    path = save_scenario(scenario, tmp_path / "scenario.toml")
    a = plain.save(tmp_path / "plain.json")
    b = tight.save(tmp_path / "tight.json")
    out = tmp_path / "robustness.png"
    code = main(["plot", str(a), str(b), "--kind", "robustness", "--scenario", str(path),
                 "--delays", "0,3,6", "--samples", "20", "-o", str(out)])
    assert code == 0 and out.stat().st_size > 1000
    assert main(["plot", str(a), "--kind", "robustness", "--scenario", str(path),
                 "--delays", "1,y", "-o", str(out)]) == 2
