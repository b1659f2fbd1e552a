"""Delay robustness: the loss-of-separation rate against the timing-error bound."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.figures.canvas import new_figure, save_figure


def robustness_figure(curves: Sequence, labels: Sequence[str], model: str = "shift",
                      title: str = "loss of separation under timing errors"):
    """Loss rate against the error bound ``D``, one line per plan.

    Parameters
    ----------
    curves
        Per plan ``(delays_s, loss_rates)``: the bounds ``D`` and, at each, the share of
        Monte Carlo samples that lost separation (:func:`mctp.plans.robustness.delay_robustness`).
    labels
        One legend label per curve (e.g. the buffer the plan was made with).
    model
        The error model, for the axis label.
    title
        Figure title.
    """
    if len(curves) != len(labels):
        raise InputError(f"robustness figure: {len(curves)} curves but {len(labels)} labels")
    fig = new_figure(6.4, 4.2)
    ax = fig.subplots()
    for (delays, rates), label in zip(curves, labels, strict=True):
        delays, rates = np.asarray(delays, dtype=float), np.asarray(rates, dtype=float)
        if delays.shape != rates.shape:
            raise InputError(f"robustness figure: '{label}': delays and rates differ in length")
        ax.plot(delays, 100.0 * rates, "o-", ms=4, lw=1.4, label=label)
    what = "each drone's timeline shifted by U[-D, D]" if model == "shift" else \
        "per-leg delays, accumulated, at most D"
    ax.set_xlabel(f"timing-error bound D (s): {what}")
    ax.set_ylabel("samples with a loss of separation (%)")
    ax.set_ylim(bottom=0.0)
    ax.grid(color="0.88", lw=0.6)
    if curves:
        ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return fig


def plot_robustness(curves: Sequence, path: str | Path, labels: Sequence[str],
                    model: str = "shift", title: str | None = None) -> Path:
    """:func:`robustness_figure` saved to ``path`` (PNG, SVG or PDF by the suffix)."""
    kwargs = {} if title is None else {"title": title}
    return save_figure(robustness_figure(curves, labels, model, **kwargs), path)
