"""Solver comparison: F and runtime per solver pair, per scenario, over seeds."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.figures.canvas import new_figure, save_figure


def _runtime(record: dict) -> float:
    stats = record.get("stats") or {}
    value = stats.get("runtime_s")
    return float("nan") if value is None else float(value)


def _boxes(ax, data: list[list[float]], labels: list[str]) -> None:
    """A box and the dots of each group of values; an empty group says so."""
    positions = np.arange(1, len(data) + 1)
    filled = [k for k, d in enumerate(data) if d]
    if filled:
        ax.boxplot([data[k] for k in filled], positions=positions[filled], widths=0.5,
                   medianprops={"color": "k"}, showfliers=False)
    rng = np.random.default_rng(0)
    for k, d in enumerate(data):
        if not d:
            ax.text(positions[k], 0.5, "no finished run", rotation=90, ha="center",
                    va="center", color="0.45", fontsize=8, transform=ax.get_xaxis_transform())
            continue
        jitter = rng.uniform(-0.12, 0.12, len(d))
        ax.plot(positions[k] + jitter, d, "o", ms=4, alpha=0.7, color=f"C{k % 10}")
    ax.set_xticks(positions, labels, fontsize=8, rotation=20 if len(data) > 3 else 0)
    ax.set_xlim(0.4, len(data) + 0.6)
    ax.grid(axis="y", color="0.88", lw=0.6)


def solver_comparison_figure(rows: Sequence[dict], title: str = "solver comparison"):
    """Box plots of F (top) and runtime (bottom) per solver pair, one column per scenario.

    Every run is also a dot; failed runs (status other than ``ok``) are left out and
    counted under their pair's label. A solver setting is the record's ``solver`` (else
    ``upper/lower``) with its parameters and time limit.

    Parameters
    ----------
    rows
        Result records (``runs.jsonl`` objects) with ``scenario_key`` (or ``scenario``),
        ``solver`` or ``upper`` and ``lower``, ``status``, ``F`` and ``stats.runtime_s``.
    title
        Figure title.
    """
    from mctp.figures.records import case_key, case_label, is_ok, pair_key, pair_labels

    if not rows:
        raise InputError("solver comparison: no result records")
    cases = sorted({case_key(r) for r in rows})
    names = pair_labels(list(rows))
    fig = new_figure(max(5.0, 4.2 * len(cases)), 6.8)
    axes = fig.subplots(2, len(cases), squeeze=False)
    for col, key in enumerate(cases):
        mine = [r for r in rows if case_key(r) == key]
        pairs = sorted({pair_key(r) for r in mine})
        labels, data_f, data_t = [], [], []
        for pair in pairs:
            runs = [r for r in mine if pair_key(r) == pair]
            ok = [r for r in runs if is_ok(r)]
            data_f.append([float(r["F"]) for r in ok])
            data_t.append([t for t in map(_runtime, ok) if np.isfinite(t)])
            failed = len(runs) - len(ok)
            labels.append(names[pair] + (f"\n({failed} failed)" if failed else ""))
        for metric_row, data in enumerate((data_f, data_t)):
            ax = axes[metric_row, col]
            _boxes(ax, data, labels)
            if metric_row == 0:
                ax.set_title(case_label(mine[0]), fontsize=10)
            if col == 0:
                ax.set_ylabel("F (lower is better)" if metric_row == 0 else "runtime (s)")
    fig.suptitle(title, fontsize=11)
    return fig


def plot_solver_comparison(rows: Sequence[dict], path: str | Path,
                           title: str = "solver comparison") -> Path:
    """Save :func:`solver_comparison_figure` to ``path`` (PNG, SVG or PDF by the suffix).

    Parameters
    ----------
    rows
        Result records (``runs.jsonl`` objects).
    path
        Output file.
    title
        Figure title.
    """
    return save_figure(solver_comparison_figure(rows, title), path)
