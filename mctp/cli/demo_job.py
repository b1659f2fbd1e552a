"""The demo pipeline: paper-virtual end to end, with its files and figures.

``mctp demo`` runs :func:`run_demo`: the built-in paper-virtual scenario, its control
network and flight data, the GA (its default settings) with the holding MILP (HiGHS), and the
figures, all written into one folder.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

#: The demo's conflict rules: busy-virtual's separation and temporal buffer.
DEMO_SEPARATION_M = 50.0
DEMO_BUFFER_S = 10.0


def run_demo(output: str | Path, seed: int = 7, console=None) -> Path:
    """Run the demo into ``output``; return the plan file's path.

    Parameters
    ----------
    output
        The folder for ``scenario.toml``, ``city.geojson``, ``network.npz``,
        ``plan.json`` and the figures.
    seed
        Seed of the scenario preset and of the GA.
    console
        A rich console to report to (default: a new one on stdout).
    """
    from rich.console import Console
    from rich.table import Table

    from mctp.figures import plot_city_map
    from mctp.figures.plan_3d import plot_plan_3d
    from mctp.figures.plan_map import plot_plan_map
    from mctp.figures.state_time import plot_state_time, schedule_without_holds
    from mctp.geometry.legs.flight_data import flight_summary
    from mctp.pipeline.bilevel import solve, solve_modules
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.pipeline.warmup import warm_upper_kernels
    from mctp.scenario.definition import save_scenario
    from mctp.scenario.presets import paper_virtual
    from mctp.support.kernel_loading import load_later

    console = console if console is not None else Console()
    out = Path(output)
    t0 = time.perf_counter()
    warm_upper_kernels()  # first run: the GA compiles while the geometry builds
    load_later(solve_modules("deap", "highs"))  # else: they load while its workers run
    scenario = paper_virtual(seed=seed)
    # busy-virtual's conflict rules (50 m, 10 s buffer): the lower level has work (README)
    scenario = dataclasses.replace(scenario, conflicts=dataclasses.replace(
        scenario.conflicts, separation_m=DEMO_SEPARATION_M, time_buffer_s=DEMO_BUFFER_S))
    path = save_scenario(scenario, out / "scenario.toml")
    console.print(f"[bold]{scenario.name}[/]: {len(scenario.city)} buildings, "
                  f"{len(scenario.tasks)} tasks, {len(scenario.stations)} stations (p-median) "
                  f"-> {path}")
    network = network_for(scenario, progress=True)
    network.save(out / "network.npz")
    data = flight_data_for(scenario, network, progress=True)
    summary = flight_summary(data)
    table = Table(title="paper-virtual geometry")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("control points (nodes)", f"{network.n_nodes:,}")
    table.add_row("links (directed)", f"{network.n_links:,}")
    table.add_row("network build", f"{network.build_s:.2f} s")
    table.add_row("legs (trajectories)", f"{summary['legs']:,}")
    table.add_row("leg time min / mean / max",
                  "{min} / {mean} / {max} s".format(**summary["time_s"]))
    table.add_row("leg distance min / mean / max",
                  "{min} / {mean} / {max} m".format(**summary["distance_m"]))
    table.add_row("flight data", f"{data.compute_s:.2f} s")
    console.print(table)
    example = [data.leg(0, len(scenario.stations) + k).xyz_m for k in range(3)]
    fig = plot_city_map(scenario.city, out / "city.png", scenario.stations, scenario.tasks,
                        example, title="paper-virtual: tasks, stations and three legs")
    console.print(f"figure -> {fig}")
    from mctp.solvers.upper.deap_ga import resolved_config

    # the GA's local searches on two cores: the same plan (deap_ga.search_workers) sooner
    # on an idle machine, for more CPU seconds in all
    schedule = solve(scenario, upper="deap", lower="highs", seed=seed, flight_data=data,
                     params={"workers": min(2, os.cpu_count() or 1)})
    plan_path = schedule.save(out / "plan.json")
    o, c = schedule.objective, schedule.conflicts
    ga = resolved_config(None, len(scenario.tasks))
    console.print(f"deap ({ga.population} x {ga.generations}) + highs: {o['f1_uavs']} drones, "
                  f"{o['f2_distance_m']:.0f} m flown, makespan {o['f3_makespan_s']:.1f} s, "
                  f"{c['before']} conflict(s) before holding, {c['after']} after, "
                  f"{o['f4_hold_s']:.1f} s of holding, F = {o['F']:.4f} -> {plan_path}")
    loop = schedule.stats.get("loop")
    if loop:
        held = max(loop.get("screened", 0), loop["solves"])
        console.print(f"lower level inside the GA ({loop['lower']}): {loop['plans']} candidate "
                      f"plans scored with their holds, {held} of them with conflicts to hold "
                      f"out ({loop['seconds']:.1f} s); the plan kept is the best after "
                      f"holding")
    # the 3D view (the slowest figure) is drawn on the second core meanwhile
    three_d = _in_background(plot_plan_3d, scenario, schedule, out / "plan_3d.png")
    figures = [plot_plan_map(scenario, schedule, out / "plan.png"), None,
               plot_state_time(scenario, schedule, out / "state_time.png",
                               before=schedule_without_holds(schedule))]
    figures[1] = three_d()
    console.print(f"figures -> {', '.join(str(f) for f in figures)}")
    console.print(f"check it: mctp validate {path} {plan_path}; total "
                  f"{time.perf_counter() - t0:.1f} s")
    return plan_path


def _in_background(draw, *args):
    """Start ``draw(*args)`` (a figure writing its file and returning its path) in a
    forked process; returns a function that waits for it and returns the path, drawing
    here instead when no fork is allowed or the process failed."""
    import multiprocessing as mp

    from mctp.support.process_pool import fork_pool_allowed

    if not fork_pool_allowed():
        path = draw(*args)
        return lambda: path
    process = mp.get_context("fork").Process(target=draw, args=args, daemon=True)
    process.start()

    def done():
        process.join()
        return draw(*args) if process.exitcode != 0 else Path(args[-1])

    return done
