"""``mctp scenario generate`` (and ``build``, from :mod:`mctp.cli.geo`)."""

from __future__ import annotations

import argparse

from mctp.cli.output import console
from mctp.cli.parser import add_group


def register(sub) -> None:
    """Add the ``scenario`` commands to the ``mctp`` parser's ``sub``."""
    scen = add_group(sub, "scenario", "generate scenarios")
    p = scen.add_parser("generate", help="a built-in scenario (writes its city beside it)")
    p.add_argument("--preset", choices=("paper-virtual", "real-scale", "helsinki",
                                        "busy-virtual"),
                   default="paper-virtual")  # mctp.scenario.presets.SCENARIO_PRESETS
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--tasks", type=int, default=None,
                   help="number of tasks (default: the preset's, 50, 20 or 200)")
    p.add_argument("--stations", type=int, default=None,
                   help="number of p-median stations (default: the preset's, 10, 5 or 20)")
    p.add_argument("-o", "--output", required=True, help="SCENARIO.toml")
    p.set_defaults(func=cmd_scenario_generate)
    from mctp.cli.geo import register_scenario_build

    register_scenario_build(scen)


def cmd_scenario_generate(args: argparse.Namespace) -> int:
    """Write a built-in scenario and its city."""
    from mctp.scenario.definition import save_scenario
    from mctp.scenario.presets import scenario_preset

    scenario = scenario_preset(args.preset, seed=args.seed, n_tasks=args.tasks,
                               n_stations=args.stations)
    path = save_scenario(scenario, args.output)
    console().print(f"{scenario.name}: {len(scenario.city)} buildings, "
                    f"{len(scenario.tasks)} tasks, {len(scenario.stations)} stations -> {path} "
                    f"(city: {path.parent / scenario.city_file})")
    return 0
