"""The experiment runner: local workers vs Dask, resume after a kill, config errors, report."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mctp.cli import main
from mctp.experiments.records import read_records
from mctp.experiments.report import load_records, summary_table
from mctp.scenario.definition import save_scenario
from mctp.support.input_files import load_json

GA = "params = { population = 20, generations = 5 }"

# 12 tasks and 4 stations of paper-virtual: the same city, a quick geometry
TINY = f"""
name = "tiny"
seeds = [1, 2]
time_limit_s = 30
[[scenarios]]
file = "small/scenario.toml"
objective = {{ q1 = 0.05 }}
label = "case1"
[[scenarios]]
file = "small/scenario.toml"
objective = {{ q1 = 0.5 }}
label = "case2"
[[solvers]]
upper = "deap"
lower = "none"
{GA}
[[solvers]]
upper = "deap"
lower = "highs"
{GA}
[[solvers]]
upper = "ortools"
lower = "highs"
params = {{ solution_limit = 5 }}
"""


def _write(folder: Path, text: str, name: str = "config.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _comparable(record: dict) -> dict:
    """A record without its wall-clock parts: ``stats`` and the seconds of ``history``."""
    out = {k: v for k, v in record.items() if k != "stats"}
    out["history"] = [h[1:] for h in record["history"]]
    return out


@pytest.fixture(scope="module")
def configs(virtual_scenario, tmp_path_factory):
    """A folder with ``small/scenario.toml``: paper-virtual cut to 12 tasks, 4 stations."""
    folder = tmp_path_factory.mktemp("configs")
    small = dataclasses.replace(virtual_scenario, name="small",
                                tasks=virtual_scenario.tasks[:12],
                                stations=virtual_scenario.stations[:4])
    save_scenario(small, folder / "small" / "scenario.toml")
    return folder


@pytest.fixture(scope="module")
def tiny_config(configs):
    """The 2 scenarios x 3 solver pairs x 2 seeds config."""
    return _write(configs, TINY, "tiny.toml")


@pytest.fixture(scope="module")
def pool_dir(tiny_config, tmp_path_factory):
    """The tiny config run on 2 local worker processes."""
    out = tmp_path_factory.mktemp("pool")
    assert main(["experiment", "run", str(tiny_config), "-o", str(out), "--workers", "2"]) == 0
    return out


def test_workers_and_dask_give_identical_records(tiny_config, pool_dir, tmp_path):
    """--workers 2 and a Dask LocalCluster record the same runs, stats aside."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        rc = main(["experiment", "run", str(tiny_config), "-o", str(tmp_path),
                   "--cluster", cluster.scheduler_address])
    assert rc == 0
    pool = sorted(map(_comparable, read_records(pool_dir)), key=lambda r: r["run_id"])
    dask = sorted(map(_comparable, read_records(tmp_path)), key=lambda r: r["run_id"])
    assert len(pool) == 12 and [r["status"] for r in pool] == ["ok"] * 12
    assert pool == dask
    assert len({r["run_id"] for r in pool}) == 12
    for record in pool:
        assert record["plan_file"] == f"plans/{record['run_id']}.plan.json.gz"
        plan = load_json(pool_dir / record["plan_file"])
        assert plan["format"] == "mctp.plan/1" and plan["objective"]["F"] == record["F"]
        assert (pool_dir / record["scenario_file"]).is_file()
    assert (pool_dir / "config.toml").read_text() == tiny_config.read_text()
    lines = (pool_dir / "results.csv").read_text().splitlines()
    assert len(lines) == 13 and "stats_runtime_s" in lines[0] and "history" not in lines[0]


def test_resume_after_kill_loses_nothing(configs, tmp_path):
    """A run killed midway and rerun records every run exactly once, keeping the old."""
    seeds = list(range(1, 7))
    config = _write(tmp_path, f"""
name = "resume"
seeds = {seeds}
[[scenarios]]
file = "{configs / 'small' / 'scenario.toml'}"
[[solvers]]
upper = "deap"
params = {{ population = 30, generations = 40 }}
""")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "mctp.cli", "experiment", "run",
                             str(config), "-o", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        runs = out / "runs.jsonl"
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.exists() and runs.read_bytes().count(b"\n") >= 2:
                break
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    before = read_records(out)
    assert 2 <= len(before) < len(seeds), "not interrupted midway"
    with runs.open("a") as fh:  # as if killed in the middle of a write
        fh.write('{"run_id": "cut-sh')
    assert main(["experiment", "run", str(config), "-o", str(out)]) == 0
    after = read_records(out)
    assert after[:len(before)] == before
    ids = [r["run_id"] for r in after]
    assert len(ids) == len(seeds) == len(set(ids))
    assert sorted(r["seed"] for r in after) == seeds
    assert runs.read_text().endswith("\n") and "cut-sh" not in runs.read_text()
    assert len((out / "results.csv").read_text().splitlines()) == len(seeds) + 1
    # a config with other runs adds them to the same folder; a rerun runs nothing
    more = _write(tmp_path, config.read_text().replace(f"seeds = {seeds}", "seeds = [1, 7]"),
                  "more.toml")
    assert main(["experiment", "run", str(more), "-o", str(out)]) == 0
    assert main(["experiment", "run", str(more), "-o", str(out)]) == 0
    final = read_records(out)
    assert final[:len(after)] == after and len(final) == len(seeds) + 1
    assert (out / "config.toml").read_text() == more.read_text()
    assert len(list(out.glob("config-*.toml"))) == 1


def test_resume_into_a_pruned_folder_reruns_nothing(tiny_config, pool_dir, tmp_path):
    """A run whose plan was pruned (``--keep best``) counts as done: resuming its config
    runs nothing and keeps the records; a new run is added beside them."""
    import importlib.util
    import shutil

    from mctp.experiments.config import load_config
    from mctp.experiments.runner import run_experiment

    spec = importlib.util.spec_from_file_location(
        "compact_plans", Path(__file__).resolve().parents[2] / "experiments" / "compact_plans.py")
    compact_plans = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(compact_plans)
    out = tmp_path / "pruned"
    shutil.copytree(pool_dir, out)
    assert compact_plans.main([str(out), "--keep", "best"]) == 0
    pruned = read_records(out)
    marked = [r for r in pruned if r.get("plan_pruned")]
    assert len(marked) == 12 - 2 and all(r["plan_file"] is None for r in marked)
    assert len(list((out / "plans").iterdir())) == 2
    events = []
    summary = run_experiment(load_config(tiny_config), out,
                             on_event=lambda kind, s, r: events.append(kind))
    assert (summary.total, summary.skipped, summary.ok, events) == (12, 12, 0, [])
    assert read_records(out) == pruned and len(list((out / "plans").iterdir())) == 2
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[header.index("plan_file") + 1] == "plan_pruned"
    more = _write(tiny_config.parent, TINY.replace("seeds = [1, 2]", "seeds = [2, 3]"),
                  "tiny-more.toml")
    config = load_config(more)
    one = dataclasses.replace(config, solvers=config.solvers[:1], scenarios=config.scenarios[:1])
    summary = run_experiment(one, out)
    assert (summary.total, summary.skipped, summary.ok) == (2, 1, 1)
    final = read_records(out)
    assert final[:len(pruned)] == pruned and final[-1]["seed"] == 3
    assert (out / final[-1]["plan_file"]).is_file()
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == 14 and lines[0].split(",") == header


def test_failed_run_is_recorded_and_the_rest_go_on(configs, tmp_path, capsys):
    """A run that raises is an 'error' record with its one-line message."""
    config = _write(tmp_path, f"""
name = "errors"
seeds = [1]
[[scenarios]]
file = "{configs / 'small' / 'scenario.toml'}"
[[solvers]]
upper = "deap"
params = {{ populaton = 20, generations = 5 }}
[[solvers]]
upper = "deap"
params = {{ population = 20, generations = 5 }}
""")
    assert main(["experiment", "run", str(config), "-o", str(tmp_path / "out")]) == 0
    records = {r["params"].get("population"): r for r in read_records(tmp_path / "out")}
    bad, good = records[None], records[20]
    assert bad["status"] == "error" and "populaton" in bad["error"]
    assert "\n" not in bad["error"] and bad["F"] is None and bad["plan_file"] is None
    assert good["status"] == "ok" and good["error"] is None and good["F"] > 0
    assert "1 ok, 1 errors" in capsys.readouterr().out


@pytest.mark.parametrize(("edit", "message"), [
    (("seeds =", "sedes ="), "config.toml: unknown key 'sedes'; did you mean 'seeds'?"),
    (('upper = "deap"', 'upper = "deep"'),
     "config.toml: solvers[0]: upper: unknown upper solver 'deep'"),
    (('lower = "highs"', 'lower = "hihgs"'),
     "config.toml: solvers[0]: lower: unknown lower solver 'hihgs'"),
    (("params =", "parms ="), "config.toml: solvers[0]: unknown key 'parms'; did you mean "
                              "'params'?"),
    (('preset = "paper-virtual"', 'file = "nowhere/scenario.toml"'),
     "config.toml: scenarios[0]: file: no such file 'nowhere/scenario.toml'"),
    (("q1 = 0.5", "q5 = 0.5"), "config.toml: scenarios[0]: objective: unknown key 'q5'"),
    (("seeds = [1]", "seeds = []"), "config.toml: seeds must be a non-empty list"),
])
def test_config_errors_are_one_line_with_exit_2(tmp_path, capsys, edit, message):
    """Bad configs fail before any run, in one line naming the file and field."""
    text = """seeds = [1]
[[scenarios]]
preset = "paper-virtual"
objective = { q1 = 0.5 }
[[solvers]]
upper = "deap"
lower = "highs"
params = { population = 20 }
"""
    assert edit[0] in text
    config = _write(tmp_path, text.replace(*edit))
    assert main(["experiment", "run", str(config), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mctp: error: ")
    assert message in err
    assert not (tmp_path / "out" / "runs.jsonl").exists()


def test_report_aggregates_over_seeds(pool_dir, capsys):
    """Mean, best and worst F and the means per scenario x solver match a hand count."""
    records = load_records(pool_dir)
    rows = summary_table(records)
    assert len(rows) == 6 and all(r["runs"] == 2 and r["ok"] == 2 for r in rows)
    for row in rows:
        mine = [r for r in records if (r["scenario"], r["upper"], r["lower"])
                == (row["scenario"], row["upper"], row["lower"])]
        f = [r["F"] for r in mine]
        assert row["F_mean"] == pytest.approx(sum(f) / len(f))
        assert (row["F_best"], row["F_worst"]) == (min(f), max(f))
        assert row["f1_uavs_mean"] == pytest.approx(sum(r["f1_uavs"] for r in mine) / 2)
        assert row["conflicts_after_mean"] == 0
    assert main(["experiment", "report", str(pool_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"] == json.loads(json.dumps(rows))
    assert main(["experiment", "report", str(pool_dir)]) == 0
    assert "case2" in capsys.readouterr().out


def test_report_counts_errors_and_keeps_parameters_apart():
    """Error runs count in ``runs`` only; solver entries with other params are other rows."""
    def record(seed, f, status="ok", population=20):
        return {"run_id": f"r{seed}{population}", "scenario": "s", "scenario_key": "k",
                "upper": "deap", "lower": "none", "params": {"population": population},
                "time_limit_s": None, "status": status, "F": f, "f1_uavs": 3,
                "f2_distance_m": 10.0 * seed, "f3_makespan_s": 1.0, "f4_hold_s": 0.0,
                "conflicts_before": seed, "conflicts_after": 0, "stats": {"runtime_s": seed}}

    records = [record(1, 2.0), record(2, 4.0), record(3, 9.0), record(4, None, "error"),
               record(1, 1.0, population=50)]
    small, large = summary_table(records)
    assert (small["runs"], small["ok"], large["runs"]) == (4, 3, 1)
    assert (small["F_mean"], small["F_best"], small["F_worst"]) == (5.0, 2.0, 9.0)
    assert small["f2_distance_m_mean"] == 20.0 and small["runtime_s_mean"] == 2.0
    assert small["conflicts_before_mean"] == statistics.fmean([1, 2, 3])
    assert large["params"] == {"population": 50} and large["F_best"] == 1.0


def test_report_without_runs_is_an_input_error(tmp_path, capsys):
    """A folder without runs.jsonl gives one line and exit 2."""
    assert main(["experiment", "report", str(tmp_path)]) == 2
    assert "no runs.jsonl" in capsys.readouterr().err


def test_cluster_without_distributed_names_the_fix(tiny_config, tmp_path, capsys, monkeypatch):
    """--cluster without Dask installed is one line naming the pip command."""
    monkeypatch.setitem(sys.modules, "distributed", None)
    rc = main(["experiment", "run", str(tiny_config), "-o", str(tmp_path), "--cluster",
               "tcp://127.0.0.1:8786"])
    assert rc == 2
    assert "install it with: pip install 'distributed'" in capsys.readouterr().err
