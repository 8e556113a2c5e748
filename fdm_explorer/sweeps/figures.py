"""The figures of a sweep's report: performance profiles (rliable's plot) and learning
curves with their bands over seeds, each saved with
:func:`fdm_explorer.reports.plots.save_figure`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.reports.plots import save_figure


def plot_profiles(profiles: dict[str, np.ndarray], taus: np.ndarray, path: Path, name: str) -> Path:
    """One line per method: the share of its runs (all tasks) scoring above each value."""
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    plot_utils.plot_performance_profiles(
        profiles, taus, ax=ax, xlabel=f"{name} (tau)", ylabel="share of runs scoring > tau"
    )
    ax.legend(list(profiles), fontsize=8, loc="lower left")
    ax.set_title(f"performance profile: {name}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_curves(curves: Sequence[tuple[str, dict[str, Any]]], path: Path, title: str) -> Path:
    """Each ``(label, {"steps", "mean", "min", "max"})`` as a line with its band."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    for label, c in curves:
        x = np.asarray(c["steps"], dtype=float)
        (line,) = ax.plot(x, c["mean"], "o-", ms=3, lw=1.6, label=label)
        ax.fill_between(x, c["min"], c["max"], color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("training env steps")
    ax.set_ylabel("validation tracking success")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
