"""Checkpoints of a training run: writing them crash-safe, finding the newest complete
one, and restoring a run's random-number generators from one.

A checkpoint is ``checkpoints/step-<T>/`` of the run directory: ``model.zip``,
``replay_buffer.pkl``, ``rng.pkl`` (the RNG states of Python, NumPy, torch, the action
space and the env) and ``state.json`` (the run's progress, written last);
``checkpoints/latest`` names the newest.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.files import atomic_write_bytes, atomic_write_text, dumps, fsync_dir

#: Checkpoints kept in ``checkpoints/`` (the newest ones).
KEEP_CHECKPOINTS = 2


def rng_states(model: Any, env: Any) -> dict[str, Any]:
    """The states of every random-number generator a run draws from: Python's, NumPy's
    global one (SB3 seeds it), torch's, the action space's (SB3's warm-up samples it) and
    the env's (its episode starts)."""
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 seeds it)
            "torch": torch.get_rng_state(),
            "action_space": model.action_space.np_random.bit_generator.state,
            "env": env.rng_state()}


def restore_rng_states(states: dict[str, Any], model: Any, env: Any) -> None:
    """Set every generator of :func:`rng_states` back to ``states``."""
    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])  # noqa: NPY002
    torch.set_rng_state(states["torch"])
    model.action_space.np_random.bit_generator.state = states["action_space"]
    env.set_rng_state(states["env"])


def write_checkpoint(run_dir: Path, model: Any, env: Any, state: dict[str, Any]) -> Path:
    """Save model, replay buffer, RNG states and ``state`` as ``checkpoints/step-<T>/``.

    Files are written into a fresh folder, ``state.json`` last; ``checkpoints/latest`` is
    then replaced atomically and older checkpoints beyond :data:`KEEP_CHECKPOINTS` go. A
    crash at any moment leaves the previous complete checkpoint readable.
    """
    root = run_dir / "checkpoints"
    root.mkdir(exist_ok=True)
    step = int(model.num_timesteps)
    final = root / f"step-{step:012d}"
    work = root / f".step-{step:012d}.partial"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    model.save(work / "model.zip")
    model.save_replay_buffer(work / "replay_buffer.pkl")
    with (work / "rng.pkl").open("wb") as fh:
        pickle.dump(rng_states(model, env), fh)
    for name in ("model.zip", "replay_buffer.pkl", "rng.pkl"):
        with (work / name).open("rb") as fh:
            os.fsync(fh.fileno())
    atomic_write_text(work / "state.json", dumps({**state, "timesteps": step}))
    shutil.rmtree(final, ignore_errors=True)
    os.replace(work, final)
    fsync_dir(root)
    atomic_write_text(root / "latest", final.name + "\n")
    done = sorted(p for p in root.glob("step-*") if p.is_dir())
    for old in done[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(old, ignore_errors=True)
    for stale in root.glob(".step-*.partial"):
        shutil.rmtree(stale, ignore_errors=True)
    return final


def _complete(ckpt: Path) -> dict[str, Any] | None:
    """The state of a complete checkpoint folder, or None."""
    try:
        state = json.loads((ckpt / "state.json").read_text())
    except (OSError, ValueError):
        return None
    if not all((ckpt / n).is_file() for n in ("model.zip", "replay_buffer.pkl", "rng.pkl")):
        return None
    return state if isinstance(state, dict) and "timesteps" in state else None


def latest_checkpoint(run_dir: Path) -> tuple[Path, dict[str, Any]] | None:
    """The newest complete checkpoint of ``run_dir`` and its state (None if there is none).

    ``checkpoints/latest`` is tried first, then every ``step-*`` folder, newest first."""
    root = run_dir / "checkpoints"
    candidates: list[Path] = []
    try:
        candidates.append(root / (root / "latest").read_text().strip())
    except OSError:
        pass
    candidates += sorted((p for p in root.glob("step-*") if p.is_dir()), reverse=True)
    for ckpt in candidates:
        state = _complete(ckpt)
        if state is not None:
            return ckpt, state
    return None


def restore(ckpt: Path, sac_class: Any, env: Any) -> Any:
    """The model of checkpoint ``ckpt`` (an SB3 ``sac_class``) on ``env``, with its replay
    buffer and every RNG state of :func:`rng_states`; its first rollout resets ``env``
    (``force_reset``: episodes in flight at the checkpoint start anew)."""
    model = sac_class.load(ckpt / "model.zip", env=env, device="cpu", force_reset=True)
    model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    with (ckpt / "rng.pkl").open("rb") as fh:
        restore_rng_states(pickle.load(fh), model, env)
    return model


def truncate_lines(path: Path, keep: int) -> None:
    """Keep the first ``keep`` complete lines of ``path`` (a log of which a checkpoint
    counted ``keep`` lines: those written after it belong to the lost steps)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        data = b""
    lines = data.split(b"\n")
    kept = b"".join(line + b"\n" for line in lines[:keep])
    if kept != data:
        atomic_write_bytes(path, kept)
