"""A checkpoint write killed at any moment: what is left on disk is always resumable.

The process "dies" before a line of the writer (``learning/checkpoint.py`` and the atomic
writers of ``files.py``), for every line it executes in turn: no cleanup runs after the
death, as after a SIGKILL or a power cut. Nothing here knows the writer's file names or
their order; it checks what a resume and a user reading ``checkpoints/latest`` rely on.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC  # noqa: E402

from fdm_explorer import files  # noqa: E402
from fdm_explorer.learning import checkpoint  # noqa: E402
from fdm_explorer.learning.vec_env import SB3VecEnv  # noqa: E402

WRITER_FILES = {checkpoint.__file__, files.__file__}


class Died(BaseException):
    """The simulated death (not an ``Exception``: no handler of the writer catches it)."""


class Killer:
    """``sys.settrace`` hook: the ``at``-th line executed in :data:`WRITER_FILES` raises
    :class:`Died`, and so does every line after it (no ``finally`` or ``except`` of the
    writer runs a line once dead); ``at`` None only counts the lines."""

    def __init__(self, at: int | None = None) -> None:
        self.at, self.lines = at, 0

    def __call__(self, frame, event, arg):
        return self._line if frame.f_code.co_filename in WRITER_FILES else None

    def _line(self, frame, event, arg):
        if event == "line":
            self.lines += 1
            if self.at is not None and self.lines >= self.at:
                raise Died
        return self._line


def write(run_dir: Path, model: SAC, steps: int, killer: Killer | None = None) -> bool:
    """Write the checkpoint of ``steps``; False if ``killer`` ended it first."""
    model.num_timesteps = steps
    run_dir.mkdir(exist_ok=True)
    sys.settrace(killer)
    try:
        checkpoint.write_checkpoint(run_dir, model, model.env, {"note": steps})
    except Died:
        return False
    finally:
        sys.settrace(None)
    return True


@pytest.fixture(scope="module")
def model():
    env = SB3VecEnv.make(2, level=1)
    m = SAC(
        "MlpPolicy",
        env,
        buffer_size=64,
        learning_starts=0,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8, 8]},
    )
    yield m
    env.close()


def check_readable(run_dir: Path) -> int:
    """The step count of the checkpoint a resume would load (verified), after checking
    that ``checkpoints/latest``, when present, names a complete checkpoint."""
    found = checkpoint.latest_checkpoint(run_dir)
    assert found is not None, "no complete checkpoint left"
    latest = run_dir / "checkpoints" / "latest"
    if latest.exists():
        named = run_dir / "checkpoints" / latest.read_text().strip()
        try:
            checkpoint.verify(named)
        except checkpoint.DamagedCheckpoint as exc:
            raise AssertionError(
                f"checkpoints/latest names an incomplete checkpoint: {exc}"
            ) from None
    return found[1]["timesteps"]


def test_a_checkpoint_write_killed_at_any_line_leaves_a_complete_checkpoint(model, tmp_path):
    """Two complete checkpoints (1000, 2000 steps), then the write of a third killed before
    each of its lines in turn: a resume always finds 2000 or 3000 complete (3000 from the
    moment it is once found, never lost again), ``latest`` never names an incomplete one,
    and the resumed run's next checkpoint leaves only complete checkpoints behind."""
    base = tmp_path / "base"
    assert write(base, model, 1000) and write(base, model, 2000)
    counter = Killer()  # the lines of the write to kill, undisturbed
    shutil.copytree(base, tmp_path / "count")
    assert write(tmp_path / "count", model, 3000, counter)
    total = counter.lines
    assert total > 20  # the writer was traced
    seen_new = False
    for at in range(1, total + 2):
        run_dir = tmp_path / f"k{at}"
        shutil.copytree(base, run_dir)
        finished = write(run_dir, model, 3000, Killer(at))
        assert finished == (at > total), at
        steps = check_readable(run_dir)
        assert steps in (2000, 3000), (at, steps)
        assert steps == 3000 or not seen_new, f"killed at line {at}: step 3000 lost again"
        seen_new = seen_new or steps == 3000
        assert write(run_dir, model, 4000)  # the resumed run's next checkpoint
        assert check_readable(run_dir) == 4000
        root = run_dir / "checkpoints"
        for entry in root.iterdir():  # nothing half-written left, nothing but checkpoints
            if entry.name != "latest":
                checkpoint.verify(entry)
        shutil.rmtree(run_dir)
    assert seen_new


def draws(model: SAC) -> list:
    """One draw of each generator a run uses: Python's, NumPy's, torch's, the action
    space's, and the env's (the starts of the episodes its next reset draws)."""
    import random

    import torch

    return [
        random.random(),
        np.random.random(),  # noqa: NPY002
        torch.rand(3).tolist(),
        model.action_space.sample().tolist(),
        model.env.reset().tolist(),
    ]


def test_a_resume_draws_what_the_uninterrupted_run_draws_next(model, tmp_path):
    """Restored from a checkpoint in a process whose generators are elsewhere (and after
    SB3's load has seeded them all with the run's seed), every generator, the env's
    included, gives the draws the run would have made had it gone on: the resumed run
    neither repeats its seed's first episodes nor starts a stream of its own."""
    import random

    import torch

    model.learn(40)  # the generators move on from their seeded states
    assert write(tmp_path, model, 1000)
    ckpt = checkpoint.latest_checkpoint(tmp_path)[0]
    went_on = draws(model)
    random.seed(7)
    np.random.seed(7)  # noqa: NPY002
    torch.manual_seed(7)
    env = SB3VecEnv.make(2, level=1)
    try:
        resumed = checkpoint.restore(ckpt, SAC, env)
        assert draws(resumed) == went_on
    finally:
        env.close()
