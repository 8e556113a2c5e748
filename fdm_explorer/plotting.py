"""Figures: trajectory top views (like the paper's Fig. 8) and comparisons. Headless (Agg)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fdm_explorer.config import MapConfig  # noqa: E402
from fdm_explorer.evaluate import Trajectory  # noqa: E402


def _track(ax: plt.Axes, pos_km: np.ndarray, color: str, label: str, marks: int) -> None:
    ax.plot(pos_km[:, 0], pos_km[:, 1], color=color, lw=1.4, label=label)
    ax.plot(pos_km[0, 0], pos_km[0, 1], "o", color=color, ms=6)
    ax.plot(pos_km[-1, 0], pos_km[-1, 1], "s", color=color, ms=6)
    for k in np.linspace(0, len(pos_km) - 1, marks).astype(int)[1:-1]:
        ax.annotate(f"{pos_km[k, 2]:.1f}", pos_km[k, :2], fontsize=7, color=color,
                    xytext=(3, 3), textcoords="offset points")


def plot_trajectories(trajs: Sequence[tuple[str, Trajectory]], map_cfg: MapConfig,
                      path: str | Path, title: str = "", marks: int = 6,
                      capture_distance_m: float | None = None) -> Path:
    """Top view of UCAV and target tracks, altitude [km] written along each track.

    ``trajs`` pairs a label with a trajectory; the target is drawn from the first one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax, ax_d) = plt.subplots(1, 2, figsize=(12, 5.5),
                                   gridspec_kw={"width_ratios": [1.15, 1]})
    colors = ["tab:blue", "tab:green", "tab:purple", "tab:orange"]
    first = trajs[0][1]
    _track(ax, np.asarray(first.target_pos_m) / 1000.0, "tab:red", "target", marks)
    for (label, tr), c in zip(trajs, colors, strict=False):
        _track(ax, np.asarray(tr.ucav_pos_m) / 1000.0, c, label, marks)
        ax_d.plot(tr.time_s, np.asarray(tr.distance_m) / 1000.0, color=c, label=label)
    hw = map_cfg.half_width_m / 1000.0
    ax.set_xlim(-hw, hw)
    ax.set_ylim(-hw, hw)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [km]")
    ax.set_ylabel("y north [km]")
    ax.set_title("tracks (o start, s end; numbers: altitude km)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    if capture_distance_m:
        ax_d.axhline(capture_distance_m / 1000.0, color="gray", ls="--", lw=1,
                     label="capture distance")
    ax_d.set_xlabel("time [s]")
    ax_d.set_ylabel("UCAV-target distance [km]")
    ax_d.grid(alpha=0.3)
    ax_d.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
