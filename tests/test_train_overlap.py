"""``collection = "overlapped"``: SAC's updates run while the env workers fly the next batch.

What must hold: the transitions stored are the ones the actors flew (re-flown from the
same seed with the stored actions, they give the stored observations, rewards and ends);
the updates run between a step's send and its results, as many as the serial learner's;
the setting is recorded and restored on ``--resume``; Ctrl-C, SIGTERM and SIGKILL +
``--resume`` work as they do serially (the pattern of tests/test_train.py).
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from test_train import ROOT, TINY_FLAGS, _check_resumed, _train_process, tiny  # noqa: E402

from fdm_explorer.envs.parallel import split_envs, worker_seed  # noqa: E402
from fdm_explorer.envs.vector import ExplorerVectorEnv  # noqa: E402
from fdm_explorer.learning import sb3_internals  # noqa: E402
from fdm_explorer.learning import train as training  # noqa: E402

OVERLAP_FLAGS = [*TINY_FLAGS, "--collection", "overlapped"]


def _buffer(run_dir):
    ckpt, _ = training.latest_checkpoint(run_dir)
    with (ckpt / "replay_buffer.pkl").open("rb") as fh:
        return pickle.load(fh)


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_stored_transitions_are_the_ones_the_workers_flew(tmp_path, workers):
    cfg = tiny(
        steps=1800, checkpoint_every=0, eval_every=0, collection="overlapped", workers=workers
    )
    training.train(cfg, tmp_path / "r")
    buf = _buffer(tmp_path / "r")
    n = buf.pos
    assert n == 1800 // cfg.n_envs
    # fly the stored actions again from the run's seed, in this process, each worker's
    # share in its own env seeded as that worker: every stored obs, reward, end and next
    # obs comes back (actions of another step, or a shifted obs, would not)
    seed = training.TRAIN_SEED_OFFSET + cfg.seed
    envs = [
        (lo, hi, ExplorerVectorEnv(num_envs=hi - lo, level=cfg.level))
        for lo, hi in split_envs(cfg.n_envs, workers)
    ]
    obs = np.concatenate([e.reset(seed=worker_seed(seed, lo, hi))[0] for lo, hi, e in envs])
    for t in range(n):
        np.testing.assert_array_equal(buf.observations[t], obs, err_msg=f"obs {t}")
        parts = [e.step(buf.actions[t, lo:hi]) for lo, hi, e in envs]
        obs = np.concatenate([p[0] for p in parts])
        reward = np.concatenate([p[1] for p in parts]).astype(np.float32)  # as SB3VecEnv
        done = np.concatenate([p[2] | p[3] for p in parts])
        nxt = obs.copy()
        for (lo, _, _), p in zip(envs, parts, strict=True):
            for i in np.flatnonzero(p[2] | p[3]):
                nxt[lo + i] = p[4]["final_obs"][i]
        np.testing.assert_array_equal(buf.rewards[t], reward, err_msg=f"reward {t}")
        np.testing.assert_array_equal(buf.dones[t], done, err_msg=f"done {t}")
        np.testing.assert_array_equal(buf.next_observations[t], nxt, err_msg=f"next {t}")
    assert buf.dones[:n].any()  # episode ends among them (level 1: 400-step episodes)
    for *_, e in envs:
        e.close()


@pytest.mark.slow
def test_updates_run_while_the_workers_step_and_match_the_serial_count(tmp_path, monkeypatch):
    inside = []
    real = sb3_internals.OverlappedUpdates.run_pending

    def run_pending(self):
        # called from SB3VecEnv.step between send and results: the workers are flying
        inside.append((self._pending is not None, self.env.env._in_flight))
        return real(self)

    monkeypatch.setattr(sb3_internals.OverlappedUpdates, "run_pending", run_pending)
    serial = training.train(tiny(steps=1000, eval_every=0), tmp_path / "s")
    over = training.train(tiny(steps=1000, eval_every=0, collection="overlapped"), tmp_path / "o")
    assert over["gradient_steps"] == serial["gradient_steps"] > 0
    during = [flying for pending, flying in inside if pending]
    assert len(during) >= serial["gradient_steps"] // 2 - 1  # all but the last batch's
    assert all(during[:-1]) and not during[-1]  # the last: after learn, nothing flying
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["collection"] == "overlapped"
    cfg = tomllib.loads((tmp_path / "o" / "config.toml").read_text())
    assert cfg["collection"] == "overlapped"


@pytest.mark.slow
def test_resume_keeps_the_collection_and_refuses_a_change(tmp_path, capsys):
    run_dir = tmp_path / "r"
    assert training.train(tiny(steps=1000, collection="overlapped"), run_dir)
    text = (run_dir / "config.toml").read_text()
    (run_dir / "config.toml").write_text(
        text.replace('collection = "overlapped"', 'collection = "serial"')
    )
    with pytest.raises(ValueError, match=r"collection \(overlapped -> serial\)"):
        training.resume(run_dir, steps=1400)
    (run_dir / "config.toml").write_text(text)
    training.resume(run_dir, steps=1400)
    run = json.loads((run_dir / "run.json").read_text())
    assert [r["collection"] for r in run["resumes"]] == ["overlapped"]
    assert training.latest_checkpoint(run_dir)[1]["timesteps"] == 1400


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_overlapped(tmp_path):
    run_dir = tmp_path / "r"
    total = 6000
    proc = _train_process(["--steps", str(total), *OVERLAP_FLAGS, "--run-dir", str(run_dir)])
    deadline = time.time() + 180
    while time.time() < deadline:
        found = training.latest_checkpoint(run_dir) if run_dir.exists() else None
        if found is not None and found[1]["timesteps"] >= 2000:
            break
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = training.latest_checkpoint(run_dir)[1]["timesteps"]
    assert 2000 <= killed_at < total
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "train",
            "--resume",
            str(run_dir),
            "--no-progress",
        ],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    _check_resumed(run_dir, total)
    assert tomllib.loads((run_dir / "config.toml").read_text())["collection"] == "overlapped"


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sig", "status", "how"),
    [
        (signal.SIGTERM, 143, "terminated (SIGTERM)"),
        (signal.SIGINT, 130, "interrupted"),
    ],
)
def test_sigterm_and_ctrl_c_overlapped_keep_the_checkpoint_and_resume(tmp_path, sig, status, how):
    run_dir = tmp_path / "r"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "train",
            "--steps",
            "400000",
            *OVERLAP_FLAGS,
            "--run-dir",
            str(run_dir),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.time() + 180
        while not (run_dir / "checkpoints" / "latest").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline, "no checkpoint within 180 s"
            time.sleep(0.02)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    at = training.latest_checkpoint(run_dir)[1]["timesteps"]
    assert proc.returncode == status, err
    assert out == ""
    assert err.strip().splitlines() == [
        f"fdm-explorer: {how}: continue the training from step {at:,} with: fdm-explorer "
        f"train --resume {run_dir}"
    ], err
    # and the resume command it names works, overlapped again
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "train",
            "--resume",
            str(run_dir),
            "--steps",
            str(at + 400),
            "--no-progress",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert training.latest_checkpoint(run_dir)[1]["timesteps"] == at + 400
