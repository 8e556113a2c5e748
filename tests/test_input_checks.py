"""Values checked although nothing would use them today, and work that would surprise:
a mixture weight of a target that is no mixture, fewer steps than envs, a replay buffer
larger than the free disk."""

from __future__ import annotations

import shutil
from collections import namedtuple

import pytest
from cli_runner import run_cli

FLAGS = [
    "--level",
    "1",
    "--n-envs",
    "4",
    "--eval-every",
    "0",
    "--eval-episodes",
    "1",
    "--no-progress",
    "--hyperparams",
    "net_arch=[16,16]",
    "batch_size=32",
    "learning_starts=200",
    "buffer_size=20000",
]


def test_a_negative_mixture_weight_is_refused_for_any_target(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('name = "s"\n[target]\nmodel = "random"\nmixture = { random = -1.0 }\n')
    rc, out, err = run_cli(
        ["evaluate", "--policy", "pursuit", "--episodes", "1", "--scenario", str(sc)]
    )
    assert rc == 2 and "mixture.random" in err and ">= 0" in err, err


def test_fewer_steps_than_envs_is_said(tmp_path, capsys):
    """``train --steps 1600 --n-envs 4096`` trains 4,096 steps: one warning line says so
    (checked on the run's own check, before anything is written)."""
    from types import SimpleNamespace

    import numpy as np

    from fdm_explorer.learning import train as training
    from fdm_explorer.learning.run_files import check_work

    model = SimpleNamespace(replay_buffer=SimpleNamespace(observations=np.zeros(10)))
    check_work(training.config_from(steps=1600, n_envs=4096), model, tmp_path)
    err = capsys.readouterr().err
    assert "warning: steps 1,600 is less than n_envs 4,096" in err and "4,096 steps" in err
    check_work(training.config_from(steps=4096, n_envs=4096), model, tmp_path)
    assert capsys.readouterr().err == ""


def test_a_buffer_larger_than_the_free_disk_is_refused_before_writing(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 10**6, 10**6))
    run_dir = tmp_path / "r"
    rc, out, err = run_cli(["train", "--steps", "400", *FLAGS, "--run-dir", str(run_dir)])
    assert rc == 2 and "buffer_size 20,000" in err and "free" in err, err
    assert len(err.strip().splitlines()) == 1 and not run_dir.exists()
