"""``mctp robustness``: Monte Carlo of timing errors on a plan."""

from __future__ import annotations

import argparse
import json
import sys

from mctp.cli.guards import add_force, add_strict


def register(sub) -> None:
    """Add the ``robustness`` subcommand to the ``mctp`` parser's ``sub``."""
    from mctp.plans.robustness import DELAY_MODELS

    p = sub.add_parser(
        "robustness", help="Monte Carlo of timing errors: how often a plan loses separation",
        description="mctp robustness SCENARIO.toml PLAN.json --delay-s D [--model shift|legs] "
                    "[--samples N] [--seed S] [--json]")
    p.add_argument("scenario", metavar="SCENARIO.toml")
    p.add_argument("plan", metavar="PLAN.json")
    p.add_argument("--delay-s", type=float, required=True,
                   help="bound D of the timing errors (s)")
    p.add_argument("--model", default="shift", choices=DELAY_MODELS,
                   help="shift: each drone's whole timeline off by U[-D, D]; legs: per "
                        "take-off, leg and stay a delay U[0, 2D/n], accumulated, capped at D")
    p.add_argument("--samples", type=int, default=1000, help="Monte Carlo samples (1000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true",
                   help='print {"samples", "losses", "loss_rate", "min_distance_m": '
                        '{"min", "p5", "median"}}')
    add_strict(p)
    add_force(p)
    p.set_defaults(func=cmd_robustness)


def cmd_robustness(args: argparse.Namespace) -> int:
    """Run the Monte Carlo and print its figures."""
    from mctp.plans.robustness import delay_robustness, load_plan_inputs

    scenario, schedule = load_plan_inputs(args.scenario, args.plan, args.force)
    report = delay_robustness(scenario, schedule, args.delay_s, model=args.model,
                              samples=args.samples, seed=args.seed)
    if args.json:
        sys.stdout.write(json.dumps(report.to_json()) + "\n")
        return 0
    from rich.console import Console

    console = Console()
    d = report.to_json()["min_distance_m"]
    console.print(f"{report.model} errors within {report.delay_s:g} s, {report.samples} "
                  f"samples: {report.losses} lost separation ({report.loss_rate:.1%}); closest "
                  f"approach min {d['min']:.1f} m, p5 {d['p5']:.1f} m, median "
                  f"{d['median']:.1f} m (separation {scenario.conflicts.separation_m:g} m, "
                  f"counted up to {report.screen_m:g} m)")
    for (a, b), count in sorted(report.pair_losses.items(), key=lambda kv: -kv[1]):
        console.print(f"  {a} / {b}: {count} sample(s)")
    return 0
