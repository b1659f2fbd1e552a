"""Convergence curves: the best F found against iterations and against seconds."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.figures.canvas import new_figure, save_figure


def history_array(history, label: str = "history") -> np.ndarray:
    """A ``[[seconds, iteration, F], ...]`` history as a ``(k, 3)`` float array."""
    try:
        rows = np.asarray(history, dtype=float).reshape(-1, 3)
    except (TypeError, ValueError):
        raise InputError(f"{label}: must be a list of [seconds, iteration, F] rows") from None
    return rows[np.isfinite(rows).all(axis=1)]


def convergence_figure(histories: Sequence, labels: Sequence[str] | None = None,
                       title: str = "convergence of the upper level"):
    """Best F (running minimum) against iteration (left) and wall-clock seconds (right).

    Parameters
    ----------
    histories
        One history per run: ``[[seconds, iteration, F], ...]`` (a plan's
        ``stats["history"]`` or a result record's ``history``).
    labels
        One legend label per history.
    title
        Figure title.
    """
    labels = list(labels) if labels is not None else [f"run {k + 1}"
                                                       for k in range(len(histories))]
    if len(labels) != len(histories):
        raise InputError(f"convergence: {len(histories)} histories but {len(labels)} labels")
    fig = new_figure(11.0, 4.2)
    ax_it, ax_s = fig.subplots(1, 2, sharey=True)
    drawn = 0
    for history, label in zip(histories, labels, strict=True):
        rows = history_array(history, label)
        if rows.shape[0] == 0:
            continue
        best = np.minimum.accumulate(rows[:, 2])
        line, = ax_it.step(rows[:, 1], best, where="post", lw=1.4, label=label)
        ax_s.step(rows[:, 0], best, where="post", lw=1.4, color=line.get_color())
        ax_it.plot(rows[-1, 1], best[-1], "o", ms=4, color=line.get_color())
        ax_s.plot(rows[-1, 0], best[-1], "o", ms=4, color=line.get_color())
        drawn += 1
    ax_it.set_xlabel("iteration (generation)")
    ax_s.set_xlabel("wall-clock time (s)")
    ax_it.set_ylabel("best F")
    for ax in (ax_it, ax_s):
        ax.grid(color="0.88", lw=0.6)
    if drawn:
        ax_it.legend(fontsize=8, ncol=2 if drawn > 6 else 1)
    else:
        ax_it.text(0.5, 0.5, "no history recorded", transform=ax_it.transAxes, ha="center")
    fig.suptitle(title, fontsize=11)
    return fig


def plot_convergence(histories: Sequence, path: str | Path,
                     labels: Sequence[str] | None = None,
                     title: str = "convergence of the upper level") -> Path:
    """Save :func:`convergence_figure` to ``path`` (PNG, SVG or PDF by the suffix).

    Parameters
    ----------
    histories
        One ``[[seconds, iteration, F], ...]`` history per run.
    path
        Output file.
    labels
        One legend label per history.
    title
        Figure title.
    """
    return save_figure(convergence_figure(histories, labels, title), path)
