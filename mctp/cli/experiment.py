"""The ``mctp experiment`` commands (registered by :mod:`mctp.cli`).

``mctp experiment run CONFIG.toml -o DIR [--workers N | --cluster ADDRESS] [--strict]`` runs every
missing run of a config; ``mctp experiment report DIR [--json]`` prints the comparison
table of the runs recorded in a folder.
"""

from __future__ import annotations

import argparse
import json
import sys

from mctp.cli.guards import add_strict, at_least_one
from mctp.errors import InputError


def _describe_record(record: dict) -> str:
    if record["status"] != "ok":
        return f"error: {record['error']}"
    f = record.get("F")
    text = f"F = {f:.4f}" if isinstance(f, float) else f"F = {f}"
    return (f"{text}, {record.get('f1_uavs')} drones, conflicts {record.get('conflicts_before')}"
            f" -> {record.get('conflicts_after')} ({record['stats'].get('runtime_s', 0):.1f} s)")


def cmd_experiment_run(args: argparse.Namespace) -> int:
    """Run the missing runs of a config; exit 1 when some could not be run."""
    from rich.console import Console

    from mctp.experiments.config import check_available, load_config
    from mctp.experiments.records import read_records
    from mctp.experiments.runner import run_experiment

    config = load_config(args.config)
    check_available(config)
    if args.strict:  # every scenario file's plausibility checks, before any run
        from mctp.scenario.definition import load_scenario

        for scenario in config.scenarios:
            if scenario.path is not None:
                load_scenario(scenario.path)
    specs = config.runs()
    console = Console(soft_wrap=True)
    tty = sys.stdout.isatty()
    state = {"done": 0}
    total = len(specs)

    def line(spec, record) -> str:
        return (f"[{state['done']}/{total}] {spec.describe()} ({spec.run_id}): "
                + _describe_record(record))

    if tty:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TextColumn("{task.fields[current]}"), console=console, transient=True)
    else:
        bar = None

    def on_event(kind, spec, record):
        if kind == "running":
            if bar is not None:
                bar.update(task, current=f"running {spec.describe()}")
            return
        state["done"] += 1
        if record is not None:
            text = line(spec, record)
        else:
            text = f"[{state['done']}/{total}] {spec.describe()}: lost (rerun to retry)"
        if bar is not None:
            bar.console.print(text, markup=False, highlight=False)
            bar.update(task, advance=1, current=f"done {spec.describe()}")
        else:
            sys.stdout.write(text + "\n")
            sys.stdout.flush()

    recorded = {r["run_id"] for r in read_records(args.output)}
    state["done"] = sum(1 for spec in specs if spec.run_id in recorded)
    where = f"cluster {args.cluster}" if args.cluster else (
        f"{args.workers} worker processes" if args.workers > 1 else "this process")
    console.print(f"{config.name}: {total} runs ({len(config.scenarios)} scenarios x "
                  f"{len(config.solvers)} solvers x {len(config.seeds)} seeds), "
                  f"{state['done']} already in {args.output}; running on {where}",
                  markup=False, highlight=False)
    if bar is not None:
        bar.start()
        task = bar.add_task(config.name, total=total, completed=state["done"],
                            current="starting")
    try:
        summary = run_experiment(config, args.output, workers=args.workers,
                                 cluster=args.cluster, config_path=args.config,
                                 on_event=on_event)
    finally:
        if bar is not None:
            bar.stop()
    console.print(f"{summary.ok} ok, {summary.errors} errors, {summary.skipped} already done"
                  + (f", {len(summary.failed)} lost (rerun to retry)" if summary.failed else "")
                  + f" -> {args.output}/runs.jsonl, results.csv "
                  f"(mctp experiment report {args.output})", markup=False, highlight=False)
    return 0 if summary.complete else 1


def cmd_experiment_report(args: argparse.Namespace) -> int:
    """Print the comparison table of an experiment folder."""
    from mctp.experiments.report import load_records, render_table, summary_table

    rows = summary_table(load_records(args.folder))
    if args.json:
        sys.stdout.write(json.dumps({"rows": rows}) + "\n")
        return 0
    from rich.console import Console

    if not rows:
        raise InputError(f"{args.folder}: no runs recorded yet")
    console = Console() if sys.stdout.isatty() else Console(width=200)
    console.print(render_table(rows))
    return 0


def register(sub) -> None:
    """Add the ``experiment`` subcommands to the ``mctp`` parser's ``sub``."""
    parser = sub.add_parser("experiment", help="run experiment configs and report on them")
    commands = parser.add_subparsers(dest="experiment_command", required=True,
                                     parser_class=type(parser))
    p = commands.add_parser(
        "run", help="every missing scenario x solver x seed run of a config",
        description="Run every scenario x solver x seed of CONFIG that DIR does not hold "
                    "yet; records go to DIR/runs.jsonl, plans to DIR/plans/, a flat table "
                    "to DIR/results.csv.")
    p.add_argument("config", metavar="CONFIG.toml", help="the experiment config")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=at_least_one, default=1, metavar="N",
                       help="local worker processes (default 1: this process)")
    where.add_argument("--cluster", metavar="ADDRESS",
                       help="a Dask scheduler address, e.g. tcp://host:8786")
    add_strict(p)
    p.set_defaults(func=cmd_experiment_run)
    p = commands.add_parser("report", help="the comparison table of an experiment folder")
    p.add_argument("folder", metavar="DIR", help="an experiment output folder")
    p.add_argument("--json", action="store_true", help='print {"rows": [...]} as JSON')
    p.set_defaults(func=cmd_experiment_report)
