"""The files of a training run directory besides its checkpoints: ``run.json`` (the
run's record: its command, versions, resumes and result), ``config.toml`` read back on
resume, and the checks a new run makes of its work before it writes anything. A damaged
record or configuration is a one-line ``ValueError`` naming the file: never replaced."""

from __future__ import annotations

import json
import shutil
import sys
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

from fdm_explorer.files import atomic_write_text
from fdm_explorer.learning.settings import TrainConfig, load_config, write_config


def check_work(cfg: TrainConfig, model: Any, run_dir: Path) -> None:
    """Before a new run writes anything: a warning line when ``steps`` is less than one step
    of every env (``n_envs`` steps are trained), and a one-line ``ValueError`` when the
    replay buffer each checkpoint writes (its arrays' size; there is one at the end at
    least) exceeds the free space of the file system ``run_dir`` goes on."""
    if cfg.steps < cfg.n_envs:
        print(
            f"fdm-explorer: warning: steps {cfg.steps:,} is less than n_envs "
            f"{cfg.n_envs:,}: one step of every env trains {cfg.total_steps:,} steps",
            file=sys.stderr,
        )
    buffer = model.replay_buffer
    size = sum(v.nbytes for v in vars(buffer).values() if hasattr(v, "nbytes"))
    where = next(p for p in (run_dir, *run_dir.absolute().parents) if p.exists())
    free = shutil.disk_usage(where).free
    if size > free:
        raise ValueError(
            f"buffer_size {cfg.buffer_size:,}: the replay buffer each checkpoint "
            f"writes takes {size / 1e9:.2f} GB, more than the {free / 1e9:.2f} GB "
            f"free on {where}: lower buffer_size or free some space"
        )


def load_run_config(run_dir: Path) -> TrainConfig:
    """The configuration of the run in ``run_dir`` (its ``config.toml``); a one-line
    ``ValueError`` naming that file, not ``--config`` (which a resume does not take)."""
    path = run_dir / "config.toml"
    try:
        cfg = load_config(path)
    except ValueError as exc:
        why = str(exc).replace(f"--config {str(path)!r}", "").strip(" :")
        raise ValueError(
            f"--resume {str(run_dir)!r}: the run's configuration {str(path)!r} "
            f"{why}: put it back (or start a new run)"
        ) from None
    if "select_alpha" not in tomllib.loads(path.read_text()):
        cfg = replace(cfg, select_alpha=0.0)  # a run from before the rule keeps its own
    return cfg


def record_steps(run_dir: Path, cfg: TrainConfig) -> None:
    """Write the new total of ``cfg`` into the run's ``config.toml`` (its last note kept)."""
    path = run_dir / "config.toml"
    lines = path.read_text().splitlines()
    note = (
        lines[-1][2:]
        if len(lines) > 1 and lines[-1].startswith("# ") and not lines[-1].startswith("# unset")
        else None
    )
    write_config(cfg, path, note=note)


def read_run_record(run_dir: Path) -> dict[str, Any]:
    """The run's ``run.json`` ({} if there is none); one that is not a JSON object is a
    one-line ``ValueError`` naming it: the run's history is never silently replaced."""
    path = run_dir / "run.json"
    try:
        run = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise ValueError(
            f"the run's record {str(path)!r} cannot be read ({exc}): put it "
            "back, or move it aside to go on without the run's history"
        ) from None
    if not isinstance(run, dict):
        raise ValueError(
            f"the run's record {str(path)!r} is not a JSON object: put it back, "
            "or move it aside to go on without the run's history"
        )
    return run


def record_resume(run_dir: Path, record: dict[str, Any]) -> None:
    """Append ``record`` to run.json's ``resumes``."""
    run = read_run_record(run_dir)
    run.setdefault("resumes", []).append(record)
    atomic_write_text(run_dir / "run.json", json.dumps(run, indent=2))


def record_result(run_dir: Path, summary: dict[str, Any]) -> None:
    """Add the run's cost so far to run.json (``result``: env steps, episodes, gradient
    steps, training and validation wall-clock [s]), e.g. for ``fdm-explorer transfer``."""
    run = read_run_record(run_dir)
    run["result"] = {
        k: summary[k]
        for k in ("timesteps", "episodes", "gradient_steps", "train_wall_s", "eval_wall_s")
    }
    atomic_write_text(run_dir / "run.json", json.dumps(run, indent=2))
