"""The committed ``results/`` stays small: only the plans that something reads are kept.

A run plan stays when it is the best run of its case (:func:`mctp.figures.records.best_runs`,
what the results tables, the figures and the notebook read); the other runs keep their
records with ``"plan_pruned": true`` (``experiments/compact_plans.py --keep best``). A plan
not of a best run stays only when it is listed in :data:`REFERENCED` with what reads it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mctp.experiments.report import load_records
from mctp.figures.records import best_runs, plan_path

RESULTS = Path(__file__).resolve().parents[2] / "results"
#: The most the committed results folder may hold, in bytes.
MAX_BYTES = 3_000_000
#: Plans kept although no run record names them, and what reads them.
REFERENCED = {
    "busy/plans/d91af7ea4646.plan.json.gz":
        "docs/robustness.md: the 10 s-buffer plan of the robustness table and figure, "
        "re-held without a buffer as robustness/plan_b0 (kept with --also)",
    "busy/robustness/plan_b0.plan.json.gz":
        "the input of the documented `mctp robustness` and `mctp plot --kind robustness` "
        "commands on busy-virtual",
}
FOLDERS = sorted(p.name for p in RESULTS.iterdir() if (p / "runs.jsonl").is_file()) \
    if RESULTS.is_dir() else []


def test_committed_results_are_under_the_size_limit():
    """Every file under ``results/`` counted, the folder is under :data:`MAX_BYTES`."""
    assert FOLDERS, "no committed results folder"
    size = sum(p.stat().st_size for p in RESULTS.rglob("*") if p.is_file())
    assert size < MAX_BYTES, f"results/ holds {size:,} bytes (at most {MAX_BYTES:,})"


@pytest.mark.parametrize("name", FOLDERS)
def test_every_kept_plan_is_a_best_run_or_referenced(name):
    """The plans on disk are the best runs' plans (all there) and the referenced ones."""
    folder = RESULTS / name
    best = best_runs(load_records(folder))
    assert best
    wanted = {plan_path(folder, r).relative_to(RESULTS).as_posix() for r in best.values()}
    on_disk = {p.relative_to(RESULTS).as_posix() for p in folder.rglob("*.plan.json*")}
    on_disk |= {p.relative_to(RESULTS).as_posix() for p in (folder / "plans").iterdir()}
    referenced = {p for p in REFERENCED if p.startswith(f"{name}/")}
    assert on_disk == wanted | referenced


@pytest.mark.parametrize("plan", sorted(REFERENCED))
def test_referenced_plans_are_there(plan):
    """Each plan :data:`REFERENCED` names is committed."""
    assert (RESULTS / plan).is_file()
