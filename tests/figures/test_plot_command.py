"""`mctp plot`: each kind writes its figure; bad input is one line and exit code 2."""

from __future__ import annotations

import pytest

from tests.cli_run import run


@pytest.fixture(scope="module")
def plan_and_scenario(results_dir, records):
    """A plan file of the fixture and its scenario file."""
    from mctp.figures.records import plan_path

    record = next(r for r in records if r["status"] == "ok")
    return plan_path(results_dir, record), results_dir / record["scenario_file"]


@pytest.mark.parametrize(("kind", "suffix"), [("map", ".png"), ("map3d", ".svg"),
                                              ("state-time", ".png"), ("convergence", ".svg")])
def test_plot_kinds(capsys, tmp_path, plan_and_scenario, kind, suffix):
    """Every kind renders a non-trivial file and says where."""
    plan, scenario = plan_and_scenario
    out = tmp_path / f"fig{suffix}"
    extra = ["--before"] if kind == "state-time" else []
    code, stdout, err = run(capsys, "plot", plan, "--scenario", scenario, "--kind", kind,
                            "-o", out, *extra)
    assert code == 0, err
    assert out.stat().st_size > 20_000
    assert str(out.name) in stdout


def test_plot_html(capsys, tmp_path, plan_and_scenario):
    """map3d to .html writes the interactive page."""
    pytest.importorskip("plotly")
    plan, scenario = plan_and_scenario
    out = tmp_path / "plan.html"
    code, _, err = run(capsys, "plot", plan, "--scenario", scenario, "--kind", "map3d",
                       "-o", out)
    assert code == 0, err
    assert out.stat().st_size > 1_000_000  # plotly.js embedded: works offline


def test_convergence_of_several_plans(capsys, tmp_path, results_dir, records):
    """Convergence takes several plans and no scenario."""
    from mctp.figures.records import plan_path

    plans = [plan_path(results_dir, r) for r in records if r["status"] == "ok"]
    code, _, err = run(capsys, "plot", *plans, "--kind", "convergence", "-o", tmp_path / "c.png")
    assert code == 0, err


@pytest.mark.parametrize(("args", "fragments"), [
    (["missing.json", "--kind", "map"], ["missing.json", "no such file"]),
    (["{plan}", "--scenario", "nowhere.toml", "--kind", "map"], ["nowhere.toml"]),
    (["{plan}", "--scenario", "{scenario}", "--kind", "mapp"],
     ["unknown figure kind 'mapp'", "did you mean 'map'"]),
    (["{plan}", "--kind", "state-time"], ["--scenario SCENARIO.toml is required"]),
    (["{plan}", "{plan}", "--scenario", "{scenario}", "--kind", "map"], ["give one PLAN"]),
    (["{plan}", "--scenario", "{scenario}", "--kind", "map", "--before"], ["--before"]),
    (["{plan}", "--scenario", "{scenario}", "--kind", "map", "-o", "{tmp}/f.html"],
     ["map3d only"]),
])
def test_plot_errors(capsys, tmp_path, plan_and_scenario, args, fragments):
    """Missing files, bad kinds and bad combinations: one line on stderr, exit code 2."""
    plan, scenario = plan_and_scenario
    argv = [a.format(plan=plan, scenario=scenario, tmp=tmp_path) for a in args]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "f.png")]
    code, _, err = run(capsys, "plot", *argv)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0]
    assert not (tmp_path / "f.png").exists()


def test_plot_bad_suffix(capsys, tmp_path, plan_and_scenario):
    """An output file that is not .png/.svg/.pdf is refused."""
    plan, scenario = plan_and_scenario
    code, _, err = run(capsys, "plot", plan, "--scenario", scenario, "-o", tmp_path / "f.gif")
    assert code == 2 and "must end in" in err


def test_plot_wrong_scenario(capsys, tmp_path, plan_and_scenario, virtual_scenario):
    """A plan made for another scenario is refused (its fingerprint differs); with
    ``--force``, a plan whose nodes are not in the scenario is still refused, naming one."""
    import dataclasses

    from mctp.scenario.definition import save_scenario

    plan, _ = plan_and_scenario
    renamed = dataclasses.replace(virtual_scenario, tasks=tuple(
        dataclasses.replace(t, id=f"t{k}") for k, t in enumerate(virtual_scenario.tasks)))
    other = save_scenario(renamed, tmp_path / "other.toml")
    code, _, err = run(capsys, "plot", plan, "--scenario", other, "-o", tmp_path / "f.png")
    assert code == 2 and "its tasks differ" in err and "--force" in err
    code, _, err = run(capsys, "plot", plan, "--scenario", other, "-o", tmp_path / "f.png",
                       "--force")
    assert code == 2 and "is not in" in err
