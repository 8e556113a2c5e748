"""Checkpoints of a training run: writing them crash-safe, finding the newest complete
one, and restoring a run's random-number generators from one.

A checkpoint is ``checkpoints/step-<T>/`` of the run directory: ``model.zip``,
``replay_buffer.pkl``, ``rng.pkl`` (the RNG states of Python, NumPy, torch, the action
space and the env) and ``state.json`` (the run's progress and configuration, and the sha256
of each other file: written last); ``checkpoints/latest`` names the newest.

:func:`latest_checkpoint` verifies a checkpoint's files against those checksums: a damaged
one (a truncated file, a bad ``state.json``, a missing ``model.zip``) is passed over for the
previous complete one, and reported (:class:`Skipped`). Checkpoints of older versions,
without checksums, still load (:func:`restore` then names the file it cannot read).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import random
import re
import shutil
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from fdm_explorer.files import atomic_write_bytes, atomic_write_text, dumps, fsync_dir

#: Checkpoints kept in ``checkpoints/`` (the newest ones).
KEEP_CHECKPOINTS = 2

#: The files of a checkpoint besides ``state.json`` (whose ``files`` holds their sha256).
FILES = ("model.zip", "replay_buffer.pkl", "rng.pkl")


class Skipped(NamedTuple):
    """A checkpoint passed over: its folder, its step count (from its name) and why."""

    path: Path
    timesteps: int | None
    reason: str


class DamagedCheckpoint(ValueError):
    """A file of a checkpoint without checksums could not be read (:func:`restore`)."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def rng_states(model: Any, env: Any) -> dict[str, Any]:
    """The states of every random-number generator a run draws from: Python's, NumPy's
    global one (SB3 seeds it), torch's, the action space's (SB3's warm-up samples it) and
    the env's (its episode starts)."""
    import torch

    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 seeds it)
        "torch": torch.get_rng_state(),
        "action_space": model.action_space.np_random.bit_generator.state,
        "env": env.rng_state(),
    }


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
    crash at any moment leaves the previous complete checkpoint readable; a write that
    fails (a full disk) is an ``OSError`` naming the file, the partial folder removed.
    """
    root = run_dir / "checkpoints"
    root.mkdir(exist_ok=True)
    step = int(model.num_timesteps)
    final = root / f"step-{step:012d}"
    work = root / f".step-{step:012d}.partial"
    shutil.rmtree(work, ignore_errors=True)
    name = "model.zip"
    try:
        work.mkdir()
        model.save(work / name)
        name = "replay_buffer.pkl"
        model.save_replay_buffer(work / name)
        name = "rng.pkl"
        with (work / name).open("wb") as fh:
            pickle.dump(rng_states(model, env), fh)
        for name in FILES:
            with (work / name).open("rb") as fh:
                os.fsync(fh.fileno())
        files = {name: file_sha256(work / name) for name in FILES}
        name = "state.json"
        atomic_write_text(work / name, dumps({**state, "timesteps": step, "files": files}))
    except OSError as exc:  # e.g. the disk full: name the file, leave no partial folder
        shutil.rmtree(work, ignore_errors=True)
        raise OSError(
            exc.errno,
            f"cannot write checkpoint {final.name} ({exc.strerror or exc}"
            "; the previous checkpoint is kept)",
            str(final / name),
        ) from exc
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


def step_of(ckpt: Path) -> int | None:
    """The step count in a checkpoint folder's name (``step-<T>``), or None."""
    m = re.fullmatch(r"step-(\d+)", ckpt.name)
    return int(m.group(1)) if m else None


def verify(ckpt: Path) -> dict[str, Any]:
    """The state of checkpoint folder ``ckpt`` once its files are checked: present, and
    matching the checksums of its ``state.json`` (when it has them); otherwise a
    :class:`DamagedCheckpoint` naming the file."""
    path = ckpt / "state.json"
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        raise DamagedCheckpoint(path, "missing") from None
    except (OSError, ValueError) as exc:
        raise DamagedCheckpoint(path, f"unreadable ({type(exc).__name__})") from None
    if not isinstance(state, dict) or not isinstance(state.get("timesteps"), int):
        raise DamagedCheckpoint(path, "incomplete (no step count)")
    sums = state.get("files")
    for name in FILES:
        if not (ckpt / name).is_file():
            raise DamagedCheckpoint(ckpt / name, "missing")
        if isinstance(sums, dict) and file_sha256(ckpt / name) != sums.get(name):
            raise DamagedCheckpoint(
                ckpt / name, "damaged (its sha256 is not the one state.json recorded)"
            )
    return state


def candidates(run_dir: Path) -> list[Path]:
    """The checkpoint folders of ``run_dir``, newest first: ``checkpoints/latest``'s, then
    every ``step-*`` folder by step count."""
    root = run_dir / "checkpoints"
    found: list[Path] = []
    try:
        found.append(root / (root / "latest").read_text().strip())
    except OSError:
        pass
    found += sorted((p for p in root.glob("step-*") if p.is_dir()), reverse=True)
    out: list[Path] = []
    for p in found:
        if p.is_dir() and p not in out:
            out.append(p)
    return out


def latest_checkpoint(
    run_dir: Path,
    skipped: list[Skipped] | None = None,
) -> tuple[Path, dict[str, Any]] | None:
    """The newest complete, verified checkpoint of ``run_dir`` and its state (None if there
    is none); the damaged ones passed over on the way are appended to ``skipped`` (and
    those already in it are passed over)."""
    passed = {s.path for s in skipped or ()}
    for ckpt in candidates(run_dir):
        if ckpt in passed:
            continue
        try:
            return ckpt, verify(ckpt)
        except DamagedCheckpoint as exc:
            if skipped is not None:
                skipped.append(Skipped(ckpt, step_of(ckpt), f"{exc.path.name} {exc.reason}"))
    return None


def skipped_note(skipped: list[Skipped], resumed_at: int) -> str:
    """One line: the checkpoints passed over, the file of each, and the steps lost."""
    newest = max((s.timesteps for s in skipped if s.timesteps is not None), default=None)
    lost = f"{newest - resumed_at:,} steps lost" if newest is not None else "steps lost"
    what = "; ".join(f"{s.path.name}: {s.reason}" for s in skipped)
    return (
        f"checkpoint(s) passed over as damaged ({what}; kept as damaged-step-*): "
        f"resuming from step {resumed_at:,} ({lost})"
    )


def restore(ckpt: Path, sac_class: Any, env: Any) -> Any:
    """The model of checkpoint ``ckpt`` (an SB3 ``sac_class``) on ``env``, with its replay
    buffer and every RNG state of :func:`rng_states`; its first rollout resets ``env``
    (``force_reset``: episodes in flight at the checkpoint start anew).

    A file that cannot be read is a :class:`DamagedCheckpoint` naming it."""
    name = "model.zip"
    try:
        model = sac_class.load(ckpt / name, env=env, device="cpu", force_reset=True)
        name = "replay_buffer.pkl"
        model.load_replay_buffer(ckpt / name)
        name = "rng.pkl"
        with (ckpt / name).open("rb") as fh:
            states = pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 (any unpickling, zip or torch error)
        raise DamagedCheckpoint(ckpt / name, f"unreadable ({type(exc).__name__})") from exc
    restore_rng_states(states, model, env)
    return model


def check_lines(path: Path, keep: int) -> None:
    """A one-line ``ValueError`` if ``path`` (a log of which a checkpoint counted ``keep``
    lines) holds fewer complete JSON lines than that: a truncated or damaged log is not
    resumed silently (nor left for ``plot`` to refuse later)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        data = b""
    lines = data.split(b"\n")
    bad = next((i for i, line in enumerate(lines[:keep]) if not _json_line(line)), None)
    if len(lines) - 1 < keep or bad is not None:
        at = bad if bad is not None else len(lines) - 1
        raise ValueError(
            f"{str(path)!r} is damaged: line {at + 1} of the {keep:,} the "
            "checkpoint counted is missing or not JSON (a truncated log): put "
            "the file back to resume"
        )


def _json_line(line: bytes) -> bool:
    try:
        json.loads(line)
    except ValueError:
        return False
    return True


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
