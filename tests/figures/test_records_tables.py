"""Results records: reading them, the best run per case, and the README results script."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from mctp.errors import InputError
from mctp.figures.records import best_runs, read_runs, run_scenario
from mctp.figures.tables import markdown_table, uav_rows

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "results_readme.py"


@pytest.fixture(scope="module")
def results_readme():
    """The experiments/results_readme.py script as a module."""
    spec = importlib.util.spec_from_file_location("results_readme", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_read_runs(records):
    """Every line is read; the failed run is there with its status."""
    assert len(records) == 4
    assert sum(r["status"] == "ok" for r in records) == 3


def test_read_runs_resumed_and_truncated(tmp_path):
    """A repeated run_id keeps the last record; an unfinished last line is left out."""
    lines = [json.dumps({"run_id": "a", "F": 1.0}), json.dumps({"run_id": "b", "F": 2.0}),
             json.dumps({"run_id": "a", "F": 0.5})]
    (tmp_path / "runs.jsonl").write_text("\n".join(lines) + "\n" + '{"run_id": "c", "F',
                                         encoding="utf-8")
    assert [(r["run_id"], r["F"]) for r in read_runs(tmp_path)] == [("b", 2.0), ("a", 0.5)]


def test_read_runs_errors(tmp_path):
    """A missing file or a malformed line is an InputError naming it."""
    with pytest.raises(InputError, match="no such file"):
        read_runs(tmp_path)
    (tmp_path / "runs.jsonl").write_text('{"run_id": "a"}\nnot json\n{}\n', encoding="utf-8")
    with pytest.raises(InputError, match="line 2"):
        read_runs(tmp_path)


def test_best_runs(records, results_dir):
    """The lowest F per case; its scenario is found from the record."""
    best = best_runs(records)
    assert len(best) == 2
    for key, record in best.items():
        same = [r["F"] for r in records if r["scenario_key"] == key and r["status"] == "ok"]
        assert record["F"] == min(same)
        scenario = run_scenario(results_dir, record)
        assert len(scenario.tasks) == 50


def test_scenario_by_key_when_no_file(results_dir, records):
    """Without scenario_file, ``DIR/scenarios/<scenario_key>.toml`` is the fallback."""
    record = dict(records[0], scenario_file=None, scenario_key="nowhere")
    with pytest.raises(InputError, match="scenarios/nowhere.toml"):
        run_scenario(results_dir, record)


def test_markdown_table():
    """Pipes in cells are escaped; numbers align right."""
    text = markdown_table(["a", "b"], [["x|y", 1]], [False, True])
    assert text.splitlines() == ["| a | b |", "| --- | ---: |", "| x\\|y | 1 |"]


def _tables(text: str) -> list[list[list[str]]]:
    """The markdown tables of ``text`` as rows of cells (header and rule dropped)."""
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            current.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
        elif current:
            tables.append(current[2:])
            current = []
    return tables


def test_results_readme(tmp_path, results_dir, records, results_readme, capsys):
    """The region is replaced, the rest kept; a second run changes nothing; tables agree."""
    from mctp.figures.records import load_run_plan

    readme = tmp_path / "README.md"
    before = ("# mctp\n\n## Results\n\n<!-- results:start -->\nold\n<!-- results:end -->"
              "\n\n## Tail\n")
    readme.write_text(before, encoding="utf-8")
    assert results_readme.main([str(results_dir), "--readme", str(readme)]) == 0
    first = readme.read_text(encoding="utf-8")
    assert results_readme.main([str(results_dir), "--readme", str(readme)]) == 0
    assert readme.read_text(encoding="utf-8") == first
    assert "unchanged" in capsys.readouterr().out
    assert first.startswith("# mctp\n\n## Results\n\n<!-- results:start -->\n")
    assert first.endswith("<!-- results:end -->\n\n## Tail\n") and "\nold\n" not in first

    comparison, *per_case = _tables(first)
    assert len(comparison) == 3  # case1 deap, case1 milp (failed), case2 deap
    for row in comparison:
        case, solver, ok_runs, f_best = row[0], row[1], row[4], row[6]
        mine = [r for r in records if r["scenario"] == case and r["solver"] == solver]
        ok = [r for r in mine if r["status"] == "ok"]
        assert ok_runs == f"{len(ok)} / {len(mine)}"
        assert f_best == (f"{min(r['F'] for r in ok):.4f}" if ok else "-")
    best = best_runs(records)
    assert len(per_case) == len(best)
    for table, record in zip(per_case, best.values(), strict=True):
        expected = uav_rows(load_run_plan(results_dir, record))
        assert [row[0] for row in table] == [r["UAV"] for r in expected]
        assert [row[-1] for row in table] == [r["sequence"] for r in expected]
        assert [int(row[5]) for row in table] == [r["tasks"] for r in expected]
        assert sum(int(row[5]) for row in table) == 50
        assert f"F = {record['F']:.4f}" in first


def test_results_readme_errors(tmp_path, results_dir, results_readme, capsys):
    """No markers, or no results: exit code 2 with one line."""
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n", encoding="utf-8")
    assert results_readme.main([str(results_dir), "--readme", str(readme)]) == 2
    assert "markers" in capsys.readouterr().err
    assert results_readme.main([str(tmp_path / "none"), "--readme", str(readme)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_results_manifest(tmp_path, results_dir, records, results_readme, capsys):
    """--manifest writes DIR/README.md: one row per run with its seed, F and plan, the
    scenarios' fingerprints from the plans; a second run changes nothing."""
    import shutil

    from mctp.support.input_files import load_json

    folder = tmp_path / "results"
    shutil.copytree(results_dir, folder)
    assert results_readme.main([str(folder), "--manifest"]) == 0
    text = (folder / "README.md").read_text(encoding="utf-8")
    assert results_readme.main([str(folder), "--manifest"]) == 0
    assert (folder / "README.md").read_text(encoding="utf-8") == text
    assert "unchanged" in capsys.readouterr().out
    runs = {row[0]: row for row in _tables(text[text.index("## Runs"):])[0]}
    assert set(runs) == {r["run_id"] for r in records}
    for record in records:
        row = runs[record["run_id"]]
        assert row[4] == str(record["seed"]) and row[5] == record["status"]
        if record["status"] == "ok":
            assert row[6] == f"{record['F']:.6f}" and row[-1] == f"`{record['plan_file']}`"
            fingerprint = load_json(folder / record["plan_file"])["scenario_fingerprint"]
            assert f"| `{record['scenario_file']}` | {fingerprint} |" in text
        else:
            assert row[6] == "-" and row[-1] == "-"
    assert "## Solver comparison" in text and "## Best plan of each case" in text


def test_pruned_folder_keeps_the_tables(results_dir, pruned_results_dir, records,
                                        results_readme):
    """Pruned to the best runs' plans, a folder renders the same results tables; its
    manifest marks the other runs "pruned" and states the policy; a plan asked for a
    pruned run is a one-line error that says why."""
    from mctp.figures.records import load_run_plan

    pruned = read_runs(pruned_results_dir)
    best = {r["run_id"] for r in best_runs(records).values()}
    marked = {r["run_id"] for r in pruned if r.get("plan_pruned")}
    ok = {r["run_id"] for r in records if r["status"] == "ok"}
    assert marked == ok - best and marked
    assert sorted(p.name for p in (pruned_results_dir / "plans").iterdir()) == sorted(
        f"{run_id}.plan.json.gz" for run_id in best)
    assert results_readme.render_results(pruned_results_dir, "R") == \
        results_readme.render_results(results_dir, "R")
    text = results_readme.render_manifest(pruned_results_dir)
    runs = {row[0]: row for row in _tables(text[text.index("## Runs"):])[0]}
    assert {run_id for run_id, row in runs.items() if row[-1] == "pruned"} == marked
    assert "Plans kept: only the best run of each case" in text
    assert "compact_plans.py" in text and "--keep best" in text
    record = next(r for r in pruned if r.get("plan_pruned"))
    with pytest.raises(InputError, match="its plan was pruned") as error:
        load_run_plan(pruned_results_dir, record)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("name", ["paper", "busy"])
def test_committed_manifest_is_current(results_readme, name):
    """results/NAME/README.md is what --manifest writes from the committed results."""
    folder = SCRIPT.parents[1] / "results" / name
    expected = results_readme.render_manifest(folder, f"results/{name}")
    assert (folder / "README.md").read_text(encoding="utf-8") == expected

