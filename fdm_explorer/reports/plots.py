"""Figures, headless (Agg): trajectory top views (the paper's Fig. 8), the 3-D map view
with the capture sphere (Fig. 1), learning curves in episode blocks (Figs. 6, 7) and
comparisons. Positions are in the map frame, drawn in km."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fdm_explorer.config import MapConfig  # noqa: E402
from fdm_explorer.evaluation.runner import Trajectory  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.typing import LegendLocType


def _track(ax: plt.Axes, pos_km: np.ndarray, color: str, label: str, marks: int) -> None:
    ax.plot(pos_km[:, 0], pos_km[:, 1], color=color, lw=1.4, label=label)
    ax.plot(pos_km[0, 0], pos_km[0, 1], "o", color=color, ms=6)
    ax.plot(pos_km[-1, 0], pos_km[-1, 1], "s", color=color, ms=6)
    for k in np.linspace(0, len(pos_km) - 1, marks).astype(int)[1:-1]:
        ax.annotate(
            f"{pos_km[k, 2]:.1f}",
            (pos_km[k, 0], pos_km[k, 1]),
            fontsize=7,
            color=color,
            xytext=(3, 3),
            textcoords="offset points",
        )


_COLORS = ["tab:blue", "tab:green", "tab:purple", "tab:orange"]


def _top_view(
    ax: plt.Axes,
    trajs: Sequence[tuple[str, Trajectory]],
    map_cfg: MapConfig,
    marks: int,
    legend: LegendLocType = "upper right",
) -> None:
    """Target (of the first trajectory) and UCAV tracks over the map's square, in km."""
    _track(ax, np.asarray(trajs[0][1].target_pos_m) / 1000.0, "tab:red", "target", marks)
    for (label, tr), c in zip(trajs, _COLORS, strict=False):
        _track(ax, np.asarray(tr.ucav_pos_m) / 1000.0, c, label, marks)
    hw = map_cfg.half_width_m / 1000.0
    ax.set_xlim(-hw, hw)
    ax.set_ylim(-hw, hw)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [km]")
    ax.set_ylabel("y north [km]")
    ax.legend(loc=legend, fontsize=8)
    ax.grid(alpha=0.3)


def _distance_panel(
    ax: plt.Axes, trajs: Sequence[tuple[str, Trajectory]], capture_distance_m: float | None
) -> None:
    for (label, tr), c in zip(trajs, _COLORS, strict=False):
        ax.plot(tr.time_s, np.asarray(tr.distance_m) / 1000.0, color=c, label=label)
    if capture_distance_m:
        ax.axhline(
            capture_distance_m / 1000.0, color="gray", ls="--", lw=1, label="capture distance"
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("UCAV-target distance [km]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_trajectories(
    trajs: Sequence[tuple[str, Trajectory]],
    map_cfg: MapConfig,
    path: str | Path,
    title: str = "",
    marks: int = 6,
    capture_distance_m: float | None = None,
) -> Path:
    """Top view of UCAV and target tracks, altitude [km] written along each track.

    ``trajs`` pairs a label with a trajectory; the target is drawn from the first one.
    """
    fig, (ax, ax_d) = plt.subplots(1, 2, figsize=(12, 5.5), gridspec_kw={"width_ratios": [1.15, 1]})
    _top_view(ax, trajs, map_cfg, marks)
    ax.set_title("tracks (o start, s end; numbers: altitude km)")
    _distance_panel(ax_d, trajs, capture_distance_m)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def _finish_curve(
    fig: plt.Figure,
    ax: plt.Axes,
    ylabel: str,
    reference: tuple[float, str] | None,
    title: str,
    path: str | Path,
) -> Path:
    """The common end of a learning-curve figure: reference line, labels, legend, file."""
    if reference is not None:
        ax.axhline(reference[0], color="gray", ls="--", lw=1, label=reference[1])
    ax.set_xlabel("training episode")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig: plt.Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (PNG at ``dpi`` dots per inch; parent folders made) and
    close it; returns ``path``. Every figure of the package is saved through this."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_episodes(
    trajs: Sequence[Trajectory],
    map_cfg: MapConfig,
    path: str | Path,
    labels: Sequence[str] | None = None,
    title: str = "",
    marks: int = 6,
    capture_distance_m: float | None = None,
    per_row: int = 4,
) -> Path:
    """One column per episode (like the paper's Fig. 8): the top view of UCAV and target
    with the altitude [km] written along each track, and the distance over time below."""
    n = len(trajs)
    if n == 0:
        raise ValueError("plot_episodes needs at least one trajectory")
    labels = list(labels) if labels is not None else [f"episode {i}" for i in range(n)]
    cols = min(n, per_row)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(
        2 * rows,
        cols,
        figsize=(4.6 * cols, 6.4 * rows),
        squeeze=False,
        gridspec_kw={"height_ratios": [1.6, 0.8] * rows},
    )
    for k in range(rows * cols):
        ax, ax_d = axes[2 * (k // cols), k % cols], axes[2 * (k // cols) + 1, k % cols]
        if k >= n:
            ax.set_visible(False)
            ax_d.set_visible(False)
            continue
        pair = [("UCAV", trajs[k])]
        _top_view(ax, pair, map_cfg, marks, legend="best")
        ax.set_title(labels[k], fontsize=9)
        _distance_panel(ax_d, pair, capture_distance_m)
    fig.suptitle(title or "tracks (o start, s end; numbers: altitude km)")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_block_curve(
    episode_end: Sequence[int],
    values: Sequence[float],
    path: str | Path,
    ylabel: str,
    title: str = "",
    per_episode: Sequence[float] | None = None,
    reference: tuple[float, str] | None = None,
) -> Path:
    """A learning curve: block means ``values`` at the training episode each block ends on
    (``episode_end``), over the per-episode values (faint) if given, and a horizontal
    ``reference`` (value, label) line."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    if per_episode is not None:
        ax.plot(
            np.arange(1, len(per_episode) + 1),
            per_episode,
            color="tab:blue",
            lw=0.6,
            alpha=0.25,
            label="episode",
        )
    ax.plot(episode_end, values, "o-", color="tab:blue", ms=4, lw=1.6, label="block mean")
    return _finish_curve(fig, ax, ylabel, reference, title, path)


def capture_instant(traj: Trajectory, capture_distance_m: float) -> int:
    """Index of the first step in capture (``d <= d_th``), else of the closest approach."""
    d = np.asarray(traj.distance_m)
    inside = np.flatnonzero(d <= capture_distance_m)
    return int(inside[0]) if len(inside) else int(np.argmin(d))


def plot_map_view(
    traj: Trajectory,
    map_cfg: MapConfig,
    path: str | Path,
    capture_distance_m: float,
    instant: int | None = None,
    title: str = "",
) -> Path:
    """Write :func:`map_view_figure` to ``path``."""
    return save_figure(map_view_figure(traj, map_cfg, capture_distance_m, instant, title), path)


def map_view_figure(
    traj: Trajectory,
    map_cfg: MapConfig,
    capture_distance_m: float,
    instant: int | None = None,
    title: str = "",
) -> plt.Figure:
    """The 3-D map (like the paper's Fig. 1): the map's box, the UCAV's and the target's
    tracks, both aircraft at step ``instant`` (default :func:`capture_instant`) and the
    capture sphere of radius ``capture_distance_m`` around the target there (km axes)."""
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    u = np.asarray(traj.ucav_pos_m) / 1000.0
    t = np.asarray(traj.target_pos_m) / 1000.0
    k = capture_instant(traj, capture_distance_m) if instant is None else instant
    if not 0 <= k < len(u):
        raise ValueError(f"instant {k} is outside the episode's {len(u)} steps")
    fig = plt.figure(figsize=(8.0, 6.8))
    ax = fig.add_subplot(projection="3d")
    hw, lo, hi = map_cfg.half_width_m / 1000.0, map_cfg.h_min_m / 1000.0, map_cfg.h_max_m / 1000.0
    for a in (-hw, hw):  # the box's 12 edges
        for b in (-hw, hw):
            ax.plot([a, a], [b, b], [lo, hi], color="gray", lw=0.7)
        for z in (lo, hi):
            ax.plot([a, a], [-hw, hw], [z, z], color="gray", lw=0.7)
            ax.plot([-hw, hw], [a, a], [z, z], color="gray", lw=0.7)
    ax.plot(*u.T, color="tab:blue", lw=1.3, label="UCAV")
    ax.plot(*t.T, color="tab:red", lw=1.3, label="target")
    ax.scatter(*u[k], color="tab:blue", s=40, depthshade=False)
    ax.scatter(*t[k], color="tab:red", s=40, depthshade=False)
    r = capture_distance_m / 1000.0
    th, ph = np.meshgrid(np.linspace(0.0, 2.0 * np.pi, 36), np.linspace(0.0, np.pi, 18))
    ax.plot_surface(
        t[k, 0] + r * np.cos(th) * np.sin(ph),
        t[k, 1] + r * np.sin(th) * np.sin(ph),
        t[k, 2] + r * np.cos(ph),
        color="tab:red",
        alpha=0.15,
        linewidth=0,
    )
    d_k = traj.distance_m[k]
    where = "inside" if d_k <= capture_distance_m else "outside"
    ax.plot(
        [u[k, 0], t[k, 0]],
        [u[k, 1], t[k, 1]],
        [u[k, 2], t[k, 2]],
        "k:",
        lw=1,
        label=f"t = {traj.time_s[k]:.0f} s: d = {d_k / 1000.0:.2f} km, {where} the "
        f"capture sphere (d_th = {r:g} km)",
    )
    ax.scatter(*u[0], color="tab:blue", marker="^", s=25, depthshade=False, label="starts")
    ax.scatter(*t[0], color="tab:red", marker="^", s=25, depthshade=False)
    ax.set_xlim(-hw, hw)
    ax.set_ylim(-hw, hw)
    ax.set_zlim(lo, hi)
    ax.set_box_aspect((2 * hw, 2 * hw, hi - lo))
    ax.set_xlabel("x east [km]")
    ax.set_ylabel("y north [km]")
    ax.set_zlabel("altitude [km]")
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def plot_seed_bands(
    curves: Sequence[tuple[str, dict[str, Sequence[float]]]],
    path: str | Path,
    ylabel: str,
    title: str = "",
    reference: tuple[float, str] | None = None,
) -> Path:
    """Learning curves over seeds, one colour per curve: the mean over seeds as a line and
    the band between the seeds' min and max. Each curve is ``(label, {"episode": x,
    "mean": ..., "min": ..., "max": ...})``, ``x`` the training episode each block ends on."""
    fig, ax = plt.subplots(figsize=(8.0, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (label, c), color in zip(curves, colors * (1 + len(curves) // len(colors)), strict=False):
        x = np.asarray(c["episode"], dtype=float)
        ax.fill_between(x, c["min"], c["max"], color=color, alpha=0.2, lw=0)
        ax.plot(x, c["mean"], "o-", color=color, ms=3, lw=1.6, label=label)
    return _finish_curve(fig, ax, ylabel, reference, title, path)
