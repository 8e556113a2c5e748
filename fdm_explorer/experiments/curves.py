"""Training curves over seeds: the training episodes of runs (one per seed) in blocks of
:data:`~fdm_explorer.sim.metrics.MAR_BLOCK_EPISODES`, as the paper's MAR and BHA figures
draw them (mean over seeds with the min-max band)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.sim.metrics import MAR_BLOCK_EPISODES


def read_training_episodes(run_dir: Path) -> list[dict[str, Any]]:
    """The training episodes of a run directory (``episodes.jsonl``, one dict per episode);
    none if it has not finished one."""
    from fdm_explorer.reports.figures import read_episodes

    path = run_dir / "episodes.jsonl"
    if not path.is_file() or path.stat().st_size == 0:
        return []
    return read_episodes(run_dir)


def seed_curves(run_dirs: Sequence[Path]) -> dict[str, Any] | None:
    """MAR and BHA of the training episodes of runs (seeds) in blocks of
    :data:`MAR_BLOCK_EPISODES`, over the first ``n`` episodes of every run (``n`` the fewest
    any run finished; the last block may be shorter): at each block's last episode
    (``episode``, 1-based) the mean, min and max over runs. None if a run finished none."""
    from fdm_explorer.sim.metrics import mar_blocks

    eps = [read_training_episodes(Path(d)) for d in run_dirs]
    n = min(len(e) for e in eps)
    if n == 0:
        return None
    ends = [min(i + MAR_BLOCK_EPISODES, n) for i in range(0, n, MAR_BLOCK_EPISODES)]
    curves: dict[str, Any] = {"episode": ends, "episodes_per_seed": n}
    for name, key in (("mar", "mean_reward"), ("bha", "bha_mean")):
        blocks = np.array([mar_blocks([e[key] for e in seed_eps[:n]]) for seed_eps in eps])
        curves[name] = {
            "mean": blocks.mean(axis=0).tolist(),
            "min": blocks.min(axis=0).tolist(),
            "max": blocks.max(axis=0).tolist(),
        }
    return curves
