"""The figures of a training run directory (``fdm-explorer plot RUN_DIR``), as PNG.

From what ``fdm-explorer train`` writes (docs/training.md, the run directory): ``mar.png``
and ``bha.png``, the mean accumulated reward and behaviour angle in blocks of
:data:`~fdm_explorer.sim.metrics.MAR_BLOCK_EPISODES` training episodes (the paper's Figs.
6, 7); ``trajectories.png``, top views of the first held-out evaluation episodes (Fig. 8);
``map.png``, the 3-D map of one of them with the capture sphere (Fig. 1). The model is the
run's ``best_model.zip``, else ``final_model.zip``, else the latest checkpoint's; the
scenario it flies is the run's ``config.toml`` (``cycle_s`` the cycle; ``tau`` there is
SAC's soft-update rate), a key left out taking its default."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from fdm_explorer.sim.metrics import MAR_BLOCK_EPISODES, mar_blocks

#: The figures :func:`plot_run` writes, in order.
FIGURES = ("mar.png", "bha.png", "trajectories.png", "map.png")
#: Most evaluation episodes ``trajectories.png`` shows (one panel each).
MAX_PLOT_EPISODES = 12
#: Keys of ``config.toml`` that choose the scenario flown (``cycle_s``: the operating cycle
#: [s], ``evaluate``'s ``--tau``).
SCENARIO_KEYS = ("dynamics", "level", "target", "scenario", "boundary", "aircraft", "cycle_s")
#: The metrics ``episodes.jsonl`` must give each training episode for the curves.
CURVE_KEYS = ("mean_reward", "bha_mean")


def _run_dir(run_dir: str | Path) -> Path:
    path = Path(run_dir)
    if not path.exists():
        raise ValueError(f"run directory {str(path)!r} does not exist")
    if not path.is_dir():
        raise ValueError(
            f"run directory {str(path)!r} is not a directory (give the folder "
            "that fdm-explorer train wrote, e.g. runs/NAME)"
        )
    return path


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """The run's ``config.toml`` as a dict; one-line ``ValueError`` if missing or invalid."""
    path = _run_dir(run_dir) / "config.toml"
    if not path.is_file():
        raise ValueError(f"{path} does not exist: {run_dir} is not a training run directory")
    try:
        return tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None


def run_scenario(run_dir: str | Path) -> tuple[str, Any, Any]:
    """``(dynamics, scenario, profile)`` the run trained on, from its ``config.toml``."""
    from fdm_explorer.evaluation.runner import resolve

    cfg = read_run_config(run_dir)
    kw = {k: cfg.get(k) for k in SCENARIO_KEYS}
    dynamics = kw["dynamics"] or "kinematic"
    try:
        sc, prof = resolve(
            dynamics,
            kw["level"],
            kw["target"],
            kw["cycle_s"],
            kw["aircraft"],
            kw["scenario"] or "explorer",
            kw["boundary"],
        )
    except ValueError as exc:
        raise ValueError(f"{Path(run_dir) / 'config.toml'}: {exc}") from None
    return dynamics, sc, prof


def read_episodes(run_dir: str | Path) -> list[dict[str, Any]]:
    """The training episodes of ``episodes.jsonl``, each checked to give finite
    :data:`CURVE_KEYS`. A last line without its newline (being written) is left out."""
    path = _run_dir(run_dir) / "episodes.jsonl"
    if not path.is_file():
        raise ValueError(f"{path} does not exist: no training episodes to plot in {run_dir}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None
    lines = text.split("\n")
    out = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            if number == len(lines):  # the last line without a newline: still being written
                break
            raise ValueError(f"{path} line {number} is not JSON ({exc.msg})") from None
        bad = [k for k in CURVE_KEYS if not (isinstance(rec, dict) and _finite(rec.get(k)))]
        if bad:
            raise ValueError(
                f"{path} line {number} has no finite {', '.join(bad)} (each line "
                "is one training episode's metrics)"
            )
        out.append(rec)
    if not out:
        raise ValueError(f"{path} holds no training episodes yet")
    return out


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def run_model_path(run_dir: str | Path) -> Path:
    """The model a run's figures fly: ``best_model.zip``, else ``final_model.zip``, else
    ``checkpoints/latest`` (a folder, a link to one or a file naming one), else the
    checkpoint of the most timesteps; one-line ``ValueError`` if there is none."""
    run = _run_dir(run_dir)
    for name in ("best_model.zip", "final_model.zip"):
        if (run / name).is_file():
            return run / name
    ckpt = run / "checkpoints"
    latest = ckpt / "latest"
    if latest.is_dir() and (latest / "model.zip").is_file():
        return latest / "model.zip"
    if latest.is_file():
        named = ckpt / latest.read_text().strip() / "model.zip"
        if named.is_file():
            return named
    steps = [
        (int(m.group(1)), p)
        for p in ckpt.glob("step-*")
        if (m := re.fullmatch(r"step-(\d+)", p.name)) and (p / "model.zip").is_file()
    ]
    if steps:
        return max(steps)[1] / "model.zip"
    raise ValueError(
        f"no model in run directory {str(run)!r} (looked for best_model.zip, "
        "final_model.zip and checkpoints/*/model.zip)"
    )


def _blocks(episodes: list[dict[str, Any]], key: str) -> tuple[list[int], list[float]]:
    """Training episode (1-based count) at the end of each block, and the block means."""
    ends = [
        min(i + MAR_BLOCK_EPISODES, len(episodes))
        for i in range(0, len(episodes), MAR_BLOCK_EPISODES)
    ]
    ends = [int(episodes[e - 1].get("episode", e - 1)) + 1 for e in ends]
    return ends, mar_blocks([e[key] for e in episodes])


def _episode_label(i: int, seed: int, m: dict[str, Any]) -> str:
    if m["captured"]:
        how = f"captured at {m['time_to_capture_s']:.0f} s, hold {m['hold_ratio']:.2f}"
    else:
        how = f"not captured (final distance {m['final_distance_m'] / 1000.0:.1f} km)"
    return f"seed {seed}, episode {i}: {how}, {m['termination']}"


def plot_run(
    run_dir: str | Path, out_dir: str | Path | None = None, episodes: int = 3, seed: int = 0
) -> list[Path]:
    """Write the :data:`FIGURES` of a run into ``out_dir`` (default ``RUN_DIR/figures``)
    and return their paths. ``episodes`` evaluation episodes of ``seed`` are flown for the
    trajectory figures. Everything is checked (one-line ``ValueError``) before anything
    flies or is written; the heavy modules (torch, matplotlib) are imported after the
    run directory's files are checked, so a wrong path is refused at once."""
    if (
        isinstance(episodes, bool)
        or not isinstance(episodes, int)
        or not (1 <= episodes <= MAX_PLOT_EPISODES)
    ):
        raise ValueError(
            f"episodes must be an integer in [1, {MAX_PLOT_EPISODES}], got {episodes!r}"
        )
    run = _run_dir(run_dir)
    eps = read_episodes(run)
    dynamics, sc, prof = run_scenario(run)
    model_path = run_model_path(run)
    from fdm_explorer.evaluation.runner import run_episodes
    from fdm_explorer.policies.agents import load_policy
    from fdm_explorer.reports.plots import (
        capture_instant,
        plot_block_curve,
        plot_episodes,
        plot_map_view,
    )

    policy = load_policy(model_path, name=model_path.stem)
    out = Path(out_dir) if out_dir is not None else run / "figures"
    if out.exists() and not out.is_dir():
        raise ValueError(f"output directory {str(out)!r} is a file")

    name = run.resolve().name
    steps = eps[-1].get("timesteps")
    what = f"{name}: {len(eps)} training episodes" + (
        f", {steps:,} env steps" if isinstance(steps, int) else ""
    )
    block = f"mean of {MAR_BLOCK_EPISODES}-episode blocks"
    paths = []
    x, y = _blocks(eps, "mean_reward")
    paths.append(
        plot_block_curve(
            x,
            y,
            out / FIGURES[0],
            "MAR (mean reward per step)",
            title=f"{what} ({block})",
            per_episode=[e["mean_reward"] for e in eps],
        )
    )
    x, y = _blocks(eps, "bha_mean")
    paths.append(
        plot_block_curve(
            x,
            y,
            out / FIGURES[1],
            "BHA (mean behaviour angle / pi)",
            title=f"{what} ({block})",
            per_episode=[e["bha_mean"] for e in eps],
            reference=(0.5, "0.5: no preference"),
        )
    )

    results, trajs = run_episodes(policy, sc, prof, dynamics, episodes, seed, record=episodes)
    flown = (
        f"{name} ({model_path.name}), {dynamics}, level {sc.episode.level}, target "
        f"{sc.target.model}, map rule {sc.map.boundary}"
    )
    d_th = sc.episode.capture_distance_m
    paths.append(
        plot_episodes(
            trajs,
            sc.map,
            out / FIGURES[2],
            labels=[_episode_label(i, seed, m) for i, m in enumerate(results)],
            title=f"{flown}: tracks (o start, s end; numbers: altitude km)",
            capture_distance_m=d_th,
        )
    )
    shown = next((i for i, m in enumerate(results) if m["captured"]), 0)
    tr = trajs[shown]
    paths.append(
        plot_map_view(
            tr,
            sc.map,
            out / FIGURES[3],
            d_th,
            instant=capture_instant(tr, d_th),
            title=f"{flown}\nseed {seed}, episode {shown}",
        )
    )
    return paths
