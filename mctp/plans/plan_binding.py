"""Plans bound to their scenario: read a plan only against the scenario it was made for.

A plan records its scenario's name and fingerprint (:mod:`mctp.scenario.fingerprint`).
:func:`load_plan_for` refuses, in one line naming both scenarios, a plan whose fingerprint
is not the given scenario's: a plan made for another scenario, or for an edited copy of
its own, would otherwise be validated, drawn or re-held against data it was not planned
on. ``force=True`` reads it anyway and says so once on stderr.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from mctp.errors import InputError, InputWarning, OverrideWarning
from mctp.plans.plan_file import read_plan_file as load_schedule
from mctp.plans.schedule import Schedule
from mctp.scenario.fingerprint import PARTS, fingerprint_parts, scenario_fingerprint, short


def _list(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def mismatch(scenario, schedule: Schedule, plan_name: str) -> str | None:
    """Why ``schedule`` was not made for ``scenario`` (one line), or None when it was.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    schedule
        The plan.
    plan_name
        The plan's file name, for the message.
    """
    theirs = f"{scenario.source}'s scenario '{scenario.name}'"
    if not schedule.scenario_fingerprint:
        if schedule.scenario and schedule.scenario != scenario.name:
            return (f"{plan_name}: made for scenario '{schedule.scenario}', not for {theirs} "
                    "(the plan records no fingerprint)")
        return None
    mine = scenario_fingerprint(scenario)
    if schedule.scenario_fingerprint == mine:
        return None
    ours = fingerprint_parts(scenario)
    differ = [name for name in PARTS if name in schedule.scenario_parts
              and schedule.scenario_parts[name] != ours[name]]
    what = f": its {_list(differ)} differ" if differ else ""
    if schedule.scenario == scenario.name:
        return (f"{plan_name}: made for scenario '{scenario.name}' as it was (fingerprint "
                f"{short(schedule.scenario_fingerprint)}), not as {scenario.source} has it "
                f"(fingerprint {short(mine)}{what})")
    return (f"{plan_name}: made for scenario '{schedule.scenario}' (fingerprint "
            f"{short(schedule.scenario_fingerprint)}), not for {theirs} (fingerprint "
            f"{short(mine)}{what})")


def load_plan_for(scenario, path: str | Path, force: bool = False) -> Schedule:
    """Read the plan at ``path`` and check that it was made for ``scenario``.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario` (as loaded: its ``source`` names its file).
    path
        A ``mctp.plan/1`` file.
    force
        Read a plan made for another scenario anyway (an :class:`OverrideWarning` says
        so); what then refers to nodes the scenario lacks is the caller's to report.

    Returns
    -------
    Schedule
        The plan.

    Raises
    ------
    InputError
        One line naming both scenarios when the fingerprints differ (unless ``force``),
        and for a plan file that does not read.
    """
    path = Path(path)
    schedule = load_schedule(path)
    problem = mismatch(scenario, schedule, path.name)
    if problem is not None and not force:
        raise InputError(f"{problem}; --force checks it anyway")
    if problem is not None:
        warnings.warn(f"{problem}; checking it anyway (--force)", OverrideWarning,
                      stacklevel=2)
    elif not schedule.scenario_fingerprint:
        warnings.warn(f"{path.name}: records no scenario fingerprint (an older plan), so it "
                      f"cannot be confirmed to be made for {scenario.source}", InputWarning,
                      stacklevel=2)
    return schedule


def check_plan_nodes(scenario, schedule: Schedule, plan_label, scenario_label) -> None:
    """Refuse a plan that visits a node the scenario lacks (after ``--force``, say).

    Raises
    ------
    InputError
        One line naming the plan, the drone, the node and the scenario file, with the
        closest known node suggested.
    """
    from mctp.errors import closest_hint

    known = set(scenario.terminal_ids)
    for uav in schedule.uavs:
        for v in uav.visits:
            if v.node not in known:
                raise InputError(f"{plan_label}: uav '{uav.id}' visits '{v.node}', which is "
                                 f"not in {scenario_label}" + closest_hint(v.node, known))
