"""Convert the indented plans of experiment folders to compact ``.plan.json.gz`` plans.

Usage::

    python experiments/compact_plans.py RESULTS_DIR [RESULTS_DIR ...]

Every ``mctp.plan/1`` file ``*.json`` under each ``RESULTS_DIR`` (``plans/`` and any other
folder, e.g. ``robustness/``) is rewritten as ``<name>.plan.json.gz``
(:func:`mctp.plans.plan_file.compact_plan_bytes`) and removed once the compact file is read
back and found to be the same JSON document: equal values and the same canonical text
(which tells ``1`` from ``1.0`` and compares ``NaN``). The ``plan_file`` entries of
``runs.jsonl`` and ``results.csv`` are renamed in place, nothing else in them changes.
Prints one JSON object: per folder the plans converted, their bytes before and after, and
``identical``; exit code 1 if any plan differs (that plan is then left as it was).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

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


def main(argv: list[str] | None = None) -> int:
    """Run the script; return its exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="RESULTS_DIR to convert")
    args = parser.parse_args(argv)
    summary = [compact_folder(folder) for folder in args.folders]
    sys.stdout.write(json.dumps(summary, indent=1) + "\n")
    return 1 if any(s["differ"] for s in summary) else 0


if __name__ == "__main__":
    raise SystemExit(main())
