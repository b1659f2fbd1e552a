"""Rerun the configs behind ``results/paper`` and compare every run's plan with the stored one.

Usage::

    python benchmarks/paper_plans.py [--reference results/paper] [--out DIR] [--keep]
                                     [--workers N] [CONFIG.toml ...]

Runs each experiment config (default: ``experiments/paper_virtual.toml``,
``compare_lower.toml`` and ``paper_real.toml``) into a temporary folder with the code on
``PYTHONPATH``, then matches runs by ``run_id`` against the reference folder and compares,
per run: the record's status, objectives (F, f1..f4), conflicts before and after, the
upper and lower levels' status and the lower gap; and, where the reference kept the
plan (a committed folder keeps only each case's best run's: ``"plan_pruned": true`` on the
others), the plan file's objective block, conflicts and every drone's visits (node, kind,
arrive, work, hold, depart); plans are read plain or gzip
(:func:`mctp.support.input_files.load_json`). Runtimes,
history seconds and the layout of ``stats`` are ignored. Floats agree when within
``1e-6`` relative (plans are written rounded to 1e-6 s). Prints one JSON object:
``{"runs", "matched", "identical", "plans_compared", "plans_pruned", "differences": [...],
"missing": [...]}``; exit code 1 when any run differs or is missing.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from mctp.support.input_files import load_json

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ("experiments/paper_virtual.toml", "experiments/compare_lower.toml",
           "experiments/paper_real.toml")
RECORD_KEYS = ("status", "F", "f1_uavs", "f2_distance_m", "f3_makespan_s", "f4_hold_s",
               "conflicts_before", "conflicts_after", "upper_status", "lower_status",
               "lower_gap", "feasible")
VISIT_KEYS = ("node", "kind", "arrive_s", "work_s", "hold_s", "depart_s")


def same(a, b, rel: float = 1e-6) -> bool:
    """Equal, with floats within ``rel`` relative (and 1e-6 absolute)."""
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=rel, abs_tol=1e-6)
    return a == b


def read_runs(folder: Path) -> dict[str, dict]:
    """``run_id -> record`` of ``folder/runs.jsonl``."""
    out = {}
    for line in (folder / "runs.jsonl").read_text().splitlines():
        if line.strip():
            record = json.loads(line)
            out[record["run_id"]] = record
    return out


def compare_plans(ref: dict, new: dict) -> list[str]:
    """What differs between two ``mctp.plan/1`` files (runtimes and stats ignored)."""
    out = []
    for block in ("objective", "conflicts"):
        for key in sorted(set(ref.get(block, {})) | set(new.get(block, {}))):
            a, b = ref.get(block, {}).get(key), new.get(block, {}).get(key)
            if not same(a, b):
                out.append(f"{block}.{key}: {a} -> {b}")
    for key in ("scenario", "upper", "lower", "seed"):
        if ref.get(key) != new.get(key):
            out.append(f"{key}: {ref.get(key)} -> {new.get(key)}")
    ref_uavs = {u["id"]: u for u in ref["uavs"]}
    new_uavs = {u["id"]: u for u in new["uavs"]}
    if set(ref_uavs) != set(new_uavs):
        out.append(f"drones: {sorted(ref_uavs)} -> {sorted(new_uavs)}")
    for uid in sorted(set(ref_uavs) & set(new_uavs)):
        va, vb = ref_uavs[uid]["visits"], new_uavs[uid]["visits"]
        if len(va) != len(vb):
            out.append(f"{uid}: {len(va)} visits -> {len(vb)}")
            continue
        for k, (a, b) in enumerate(zip(va, vb, strict=True)):
            for key in VISIT_KEYS:
                if not same(a.get(key), b.get(key)):
                    out.append(f"{uid} visit {k} {key}: {a.get(key)} -> {b.get(key)}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("configs", nargs="*", default=list(CONFIGS))
    parser.add_argument("--reference", default=str(ROOT / "results" / "paper"))
    parser.add_argument("--out", default=None, help="run into this folder (default: a temp one)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--mctp", default=None,
                        help="the mctp command (default: this Python's -m mctp.cli)")
    args = parser.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="mctp-paper-plans-"))
    command = args.mctp.split() if args.mctp else [sys.executable, "-m", "mctp.cli"]
    for config in args.configs:
        path = Path(config) if Path(config).is_absolute() else ROOT / config
        subprocess.run([*command, "experiment", "run", str(path), "-o", str(out),
                        "--workers", str(args.workers)], check=True,
                       stdout=subprocess.DEVNULL)
    reference = Path(args.reference)
    ref_runs, new_runs = read_runs(reference), read_runs(out)
    differences, identical, plans_compared, plans_pruned = [], 0, 0, 0
    for run_id in sorted(set(ref_runs) & set(new_runs)):
        a, b = ref_runs[run_id], new_runs[run_id]
        found = [f"record.{k}: {a.get(k)} -> {b.get(k)}" for k in RECORD_KEYS
                 if not same(a.get(k), b.get(k))]
        if a.get("plan_file") and b.get("plan_file"):
            found += compare_plans(load_json(reference / a["plan_file"]),
                                   load_json(out / b["plan_file"]))
            plans_compared += 1
        elif a.get("plan_pruned"):
            plans_pruned += 1
        if found:
            differences.append({"run_id": run_id, "experiment": a["experiment"],
                                "solver": a["solver"], "seed": a["seed"],
                                "differences": found[:20], "count": len(found)})
        else:
            identical += 1
    missing = sorted(set(ref_runs) - set(new_runs))
    print(json.dumps({"reference": str(reference), "rerun": str(out), "runs": len(ref_runs),
                      "matched": len(set(ref_runs) & set(new_runs)), "identical": identical,
                      "plans_compared": plans_compared, "plans_pruned": plans_pruned,
                      "differences": differences, "missing": missing}, indent=1))
    return 1 if differences or missing else 0


if __name__ == "__main__":
    raise SystemExit(main())
