"""Render docs/measurements.md from the measured figures in benchmarks/measurements.json.

Usage::

    python benchmarks/measurements.py [RUN.json ...] [--data FILE] [--out FILE]
                                      [--machine TEXT] [--date YYYY-MM-DD] [--check]

The data file (``mctp.measurements/1``) holds ``machines`` (a key for each machine the
figures were measured on, and its description) and ``sections``, each with an ``id``, a
``title``, an ``intro`` and its ``figures``: ``id``, ``what``, ``command`` (what measures
it), ``value`` (a number, or a list of numbers shown as ``a / b / c``), ``unit``,
``machine`` (a key of ``machines``), ``date`` and an optional ``note``.

Each ``RUN.json`` given is a benchmark's output: one JSON document, or JSON lines. A record
with a ``figure`` member (an id of the data file) refreshes that figure: its ``value`` and
optionally ``note`` and ``command``, with ``--machine`` and ``--date`` (default: today) as
where and when it was measured, and is written back into the data file, so that the page is
always what the data file renders; records that name no figure are reported and left out.
``--check`` only compares the rendered text with ``--out`` (exit 1 if they differ).
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DATA = HERE / "measurements.json"
OUT = HERE.parent / "docs" / "measurements.md"
HEADER = """# Measurements

Measured figures of mctp, each with the command that measures it, the machine and the date.
This page is generated: edit `benchmarks/measurements.json` (or pass a benchmark's JSON output
to the script, see its docstring) and run `python benchmarks/measurements.py`.
Wall-clock figures on a shared 2-core machine vary with what else runs on it; CPU seconds,
objective values (F), counts and errors do not.
"""


def load(path: Path = DATA) -> dict:
    """The measurements data file, checked for the members the renderer needs."""
    data = json.loads(path.read_text(encoding="utf-8"))
    if data.get("format") != "mctp.measurements/1":
        raise ValueError(f"{path}: format is not mctp.measurements/1")
    machines = data["machines"]
    for section in data["sections"]:
        for fig in section["figures"]:
            missing = {"id", "what", "command", "value", "unit", "machine", "date"} - set(fig)
            if missing:
                raise ValueError(f"{path}: figure {fig.get('id')!r} lacks {sorted(missing)}")
            if fig["machine"] not in machines:
                raise ValueError(f"{path}: figure {fig['id']!r}: unknown machine "
                                 f"{fig['machine']!r}")
    return data


def number(value) -> str:
    """A figure's value as written: integers with thousands separators, floats as given."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    if isinstance(value, int) or float(value).is_integer() and abs(value) >= 1000:
        return f"{int(value):,}"
    return repr(float(value)) if abs(value) < 1000 else f"{value:,}"


def value_text(fig: dict) -> str:
    """``value unit``, a list joined by `` / ``."""
    value = fig["value"]
    text = " / ".join(number(v) for v in value) if isinstance(value, list) else number(value)
    return f"{text} {fig['unit']}".strip()


def cell(text: str) -> str:
    """Text safe in a markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def records(paths: list[Path]) -> list[dict]:
    """The JSON objects of benchmark outputs: a whole document, or one object a line."""
    out = []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        try:
            docs = [json.loads(text)]
        except json.JSONDecodeError:
            docs = [json.loads(line) for line in text.splitlines() if line.strip()]
        for doc in docs:
            for item in doc if isinstance(doc, list) else [doc]:
                out.append({"_source": path.name, **item})
    return out


def refresh(data: dict, runs: list[dict], machine: str | None, date: str) -> list[dict]:
    """Apply the runs that name a ``figure`` to ``data``; return the others."""
    figures = {f["id"]: f for s in data["sections"] for f in s["figures"]}
    if machine is not None and machine not in data["machines"]:
        same = [key for key, text in data["machines"].items() if text == machine]
        machine = same[0] if same else data["machines"].setdefault(machine, machine)
    others = []
    for run in runs:
        if "figure" not in run:
            others.append(run)
            continue
        if run["figure"] not in figures:
            raise ValueError(f"{run['_source']}: no figure {run['figure']!r} in the data")
        fig = figures[run["figure"]]
        fig["value"] = run["value"]
        for key in ("note", "command", "unit"):
            if key in run:
                fig[key] = run[key]
        fig["date"] = run.get("date", date)
        if machine is not None:
            fig["machine"] = machine
    return others


def render(data: dict) -> str:
    """The markdown page."""
    machines = data["machines"]
    lines = [HEADER]
    used = []
    for section in data["sections"]:
        lines += [f"## {section['title']}", "", section["intro"], "",
                  "| what | value | command | machine (below) | date |", "|---|---|---|---|---|"]
        for fig in section["figures"]:
            if fig["machine"] not in used:
                used.append(fig["machine"])
            what = fig["what"] + (f" ({fig['note']})" if fig.get("note") else "")
            command = cell(fig["command"])
            if not command.startswith("not scripted"):
                command = f"`{command}`"
            lines.append(f"| {cell(what)} | {cell(value_text(fig))} | {command} "
                         f"| {used.index(fig['machine']) + 1} | {fig['date']} |")
        lines.append("")
    lines += ["## Machines", ""]
    lines += [f"{i}. {machines[key]}" for i, key in enumerate(used, 1)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path, help="benchmark output (JSON or lines)")
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--machine", help="where the given runs were measured")
    parser.add_argument("--date", default=datetime.date.today().isoformat(),
                        help="when the given runs were measured (default: today)")
    parser.add_argument("--check", action="store_true",
                        help="only check that --out is what would be rendered")
    args = parser.parse_args(argv)
    try:
        data = load(args.data)
        others = refresh(data, records(args.runs), args.machine, args.date)
    except (OSError, ValueError, KeyError) as exc:
        sys.stderr.write(f"measurements: error: {exc}\n")
        return 2
    if others:
        sys.stderr.write(f"measurements: {len(others)} record(s) name no figure; left out\n")
    text = render(data)
    if args.check:
        same = args.out.exists() and args.out.read_text(encoding="utf-8") == text
        sys.stdout.write(f"{args.out}: {'up to date' if same else 'differs'}\n")
        return 0 if same else 1
    if args.runs:
        args.data.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n",
                             encoding="utf-8")
    args.out.write_text(text, encoding="utf-8")
    sys.stdout.write(f"{args.out}: written\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
