"""Convert the indented plans of experiment folders to compact ``.plan.json.gz`` plans.

Usage::

    python experiments/compact_plans.py RESULTS_DIR [RESULTS_DIR ...] [--keep all|best]

Every ``mctp.plan/1`` file ``*.json`` under each ``RESULTS_DIR`` (``plans/`` and any other
folder, e.g. ``robustness/``) is rewritten as ``<name>.plan.json.gz``
(:func:`mctp.plans.plan_file.compact_plan_bytes`) and removed once the compact file is read
back and found to be the same JSON document: equal values and the same canonical text
(which tells ``1`` from ``1.0`` and compares ``NaN``). The ``plan_file`` entries of
``runs.jsonl`` and ``results.csv`` are renamed in place, nothing else in them changes.

``--keep best`` then prunes the run plans (``plans/``) of every run but the best of each
case (:func:`mctp.figures.records.best_runs`: the ok run with the lowest F per scenario,
the first on ties), which is what the results tables, the figures and the notebook read,
and of the runs named by ``--also RUN_ID`` (a plan that a document or a study reads).
A pruned run keeps its record, F, f1..f4, conflicts and statuses: its ``plan_file``
becomes ``null`` and ``"plan_pruned": true`` is added after it in ``runs.jsonl``
(``results.csv`` is rewritten, with a ``plan_pruned`` column); the runner counts it as
done. Plans outside ``plans/`` (e.g. ``robustness/``, inputs of documented commands)
are kept. Running it again changes nothing.

Prints one JSON object: per folder the plans converted, their bytes before and after,
``identical`` and, with ``--keep best``, the plans kept and pruned and the bytes pruned;
exit code 1 if any plan differs (that plan is then left as it was).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from mctp.experiments.records import (
    PLAN_PRUNED,
    PLANS_DIR,
    RUNS_FILE,
    cut_partial_line,
    read_records,
    record_line,
    replace_atomically,
    write_results_csv,
)
from mctp.experiments.report import load_records
from mctp.figures.records import best_runs
from mctp.plans.plan_file import COMPACT_PLAN_SUFFIX, compact_plan_bytes
from mctp.plans.schedule import PLAN_FORMAT
from mctp.support.input_files import load_json

_TABLES = ("runs.jsonl", "results.csv")


def _is_plan(path: Path) -> bool:
    """Whether ``path`` is an indented (plain JSON) ``mctp.plan/1`` file."""
    if path.name.endswith(COMPACT_PLAN_SUFFIX):
        return False
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(doc, dict) and doc.get("format") == PLAN_FORMAT


def same_document(a, b) -> bool:
    """Whether two parsed JSON documents are the same: equal, and the same canonical text."""
    return a == b and json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def convert_plan(path: Path) -> tuple[Path, bool]:
    """Write ``path``'s compact twin; remove ``path`` when the twin reads back the same.

    Returns
    -------
    tuple
        ``(compact path, identical)``; when not identical both files are kept.
    """
    old = json.loads(path.read_text(encoding="utf-8"))
    target = path.with_name(path.name.removesuffix(".json") + COMPACT_PLAN_SUFFIX)
    target.write_bytes(compact_plan_bytes(old))
    identical = same_document(old, load_json(target))
    if identical:
        path.unlink()
    return target, identical


def rename_in_tables(folder: Path, renames: dict[str, str]) -> None:
    """Rename ``plan_file`` entries (``"plans/x.json"`` as JSON or a CSV field) in place."""
    if not renames:
        return
    pattern = re.compile("|".join(re.escape(old) for old in sorted(renames, key=len,
                                                                    reverse=True)))
    for name in _TABLES:
        table = folder / name
        if table.is_file():
            text = table.read_text(encoding="utf-8")
            table.write_text(pattern.sub(lambda m: renames[m.group(0)], text),
                             encoding="utf-8")


def compact_folder(folder: Path) -> dict:
    """Convert every indented plan under ``folder``; the summary of what was done."""
    plans = sorted(p for p in folder.rglob("*.json") if _is_plan(p))
    before = sum(p.stat().st_size for p in plans)
    renames, differ, after = {}, [], 0
    for path in plans:
        target, identical = convert_plan(path)
        after += target.stat().st_size
        if identical:
            relative, new = path.relative_to(folder), target.relative_to(folder)
            renames[f'"{relative.as_posix()}"'] = f'"{new.as_posix()}"'
            renames[f",{relative.as_posix()},"] = f",{new.as_posix()},"
        else:
            differ.append(str(path))
    rename_in_tables(folder, renames)
    return {"folder": str(folder), "plans": len(plans), "bytes_before": before,
            "bytes_after": after, "identical": len(plans) - len(differ), "differ": differ}


def kept_plans(records: list[dict]) -> set[str]:
    """The ``plan_file`` of the best run of each case: the run plans ``--keep best`` keeps."""
    return {r["plan_file"] for r in best_runs(records).values() if r.get("plan_file")}


def _also_kept(records: list[dict], also: set[str]) -> set[str]:
    """The plans of the ``--also`` runs among ``records`` that have one."""
    return {r["plan_file"] for r in records if r["run_id"] in also and r.get("plan_file")}


def _pruned_line(line: str, keep: set[str]) -> tuple[str, str | None]:
    """A ``runs.jsonl`` line with its run plan pruned unless kept; and the plan pruned."""
    record = json.loads(line)
    plan = record.get("plan_file")
    if not plan or plan in keep or not plan.startswith(f"{PLANS_DIR}/"):
        return line, None
    marked = {}
    for key, value in record.items():
        marked[key] = None if key == "plan_file" else value
        if key == "plan_file":
            marked[PLAN_PRUNED] = True
    return record_line(marked), plan


def prune_folder(folder: Path, also: set[str] = frozenset()) -> dict:
    """Delete every run plan of ``folder`` but the best run's of each case and the ``also``
    runs'; mark the rest.

    ``runs.jsonl`` is rewritten line by line (an unchanged record keeps its bytes) and
    moved into place, and ``results.csv`` rewritten from the records, both before a plan
    is deleted, so that an
    interruption leaves plans on disk that no record names rather than the reverse.
    """
    cut_partial_line(folder)
    records = load_records(folder)
    keep = kept_plans(records) | _also_kept(records, also)
    missing = sorted(p for p in keep if not (folder / p).is_file())
    if missing:
        raise SystemExit(f"compact_plans: {folder}: plans to keep are missing: {missing}")
    path = folder / RUNS_FILE
    lines, pruned = [], []
    for line in path.read_text(encoding="utf-8").splitlines():
        new, plan = _pruned_line(line, keep) if line.strip() else (line, None)
        lines.append(new)
        if plan:
            pruned.append(plan)
    if pruned:
        text = "".join(f"{line}\n" for line in lines)
        replace_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
        write_results_csv(folder, read_records(folder))
    stray = sorted({p.relative_to(folder).as_posix()
                    for p in (folder / PLANS_DIR).glob(f"*{COMPACT_PLAN_SUFFIX}")} - keep)
    freed = sum((folder / p).stat().st_size for p in stray)
    for plan in stray:
        (folder / plan).unlink()
    return {"kept": sorted(keep), "pruned_records": len(pruned), "pruned_files": len(stray),
            "bytes_pruned": freed}


def main(argv: list[str] | None = None) -> int:
    """Run the script; return its exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="RESULTS_DIR to convert")
    parser.add_argument("--keep", choices=("all", "best"), default="all",
                        help="which run plans stay: all (default), or the best run's of "
                             "each case only")
    parser.add_argument("--also", action="append", default=[], metavar="RUN_ID",
                        help="with --keep best: keep this run's plan too (repeatable)")
    args = parser.parse_args(argv)
    if args.also and args.keep != "best":
        parser.error("--also needs --keep best")
    summary = [compact_folder(folder) for folder in args.folders]
    if args.keep == "best":
        also = set(args.also)
        unknown = also - {r["run_id"] for f in args.folders for r in load_records(f)}
        if unknown:
            parser.error(f"--also: no run {', '.join(sorted(unknown))} in the folders")
        for entry, folder in zip(summary, args.folders, strict=True):
            entry.update(prune_folder(folder, also))
    sys.stdout.write(json.dumps(summary, indent=1) + "\n")
    return 1 if any(s["differ"] for s in summary) else 0


if __name__ == "__main__":
    raise SystemExit(main())
