"""Clients nobody here wrote, on the registered ids: the RL Zoo (rl-zoo3, in the 'test'
extra) trains, enjoys (rendering, headless) and records a video; plain SB3 loads a
shipped agent and its evaluate_policy agrees with ``fdm-explorer evaluate``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fdm_explorer
from fdm_explorer.policies.agents import AGENTS_DIR

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "fdm_explorer" / "learning" / "hyperparams" / "zoo-sac.yml"


def zoo(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m rl_zoo3.MODULE`` as docs/zoo.md gives it: train and enjoy import the
    ids with ``--gym-packages``, record_video (which has no such option) runs through
    ``python -m fdm_explorer.zoo``."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    if module == "record_video":
        head = ["fdm_explorer.zoo", module]
    else:
        head = [f"rl_zoo3.{module}", "--gym-packages", "fdm_explorer", "--num-threads", "1"]
    return subprocess.run(
        [sys.executable, "-m", *head, "--algo", "sac", "--env", fdm_explorer.ENV_ID, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_zoo_hyperparameters_are_the_projects_settings():
    """zoo-sac.yml holds, for every id, the settings of the shipped agents' training."""
    yaml = pytest.importorskip("yaml")
    conf = yaml.safe_load(CONF.read_text())
    assert set(conf) == set(fdm_explorer.ENV_IDS)
    trained = json.loads((AGENTS_DIR / "sac-kinematic-level3.json").read_text())["config"]
    for env_id, hp in conf.items():
        for key in (
            "n_envs",
            "learning_rate",
            "buffer_size",
            "learning_starts",
            "batch_size",
            "tau",
            "gamma",
            "train_freq",
            "gradient_steps",
            "ent_coef",
        ):
            assert hp[key] == trained[key], (env_id, key)
        arch = "net_arch=[" + ",".join(str(n) for n in trained["net_arch"]) + "]"
        assert arch in hp["policy_kwargs"].replace(" ", ""), (env_id, hp["policy_kwargs"])


@pytest.mark.slow
def test_zoo_trains_enjoys_with_rendering_and_records_a_video(tmp_path):
    pytest.importorskip("rl_zoo3", reason="the RL Zoo (rl-zoo3, 'test' extra) is not installed")
    pytest.importorskip("moviepy", reason="moviepy (the 'video' extra) is not installed")
    import imageio_ffmpeg

    out = zoo(
        "train",
        "--conf-file",
        str(CONF),
        "-n",
        "300",
        "--seed",
        "0",
        "-f",
        "logs",
        "--eval-freq",
        "-1",
        "--hyperparams",
        "n_envs:2",
        "learning_starts:100",
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    # enjoy without --no-render: render_mode="human", headless here (one line says so)
    out = zoo("enjoy", "-f", "logs", "--exp-id", "1", "-n", "40", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    said = [ln for ln in out.stderr.splitlines() if "render_mode='human'" in ln]
    assert len(said) == 1, out.stderr[-2000:]
    out = zoo(
        "record_video", "-f", "logs", "--exp-id", "1", "-n", "40", "-o", "videos", cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr[-2000:]
    videos = list((tmp_path / "videos").rglob("*.mp4"))
    assert len(videos) == 1, list((tmp_path / "videos").rglob("*"))
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(videos[0]))
    assert frames >= 40


@pytest.mark.slow
@pytest.mark.parametrize(
    "stem",
    [
        "sac-kinematic-level1",
        "sac-kinematic-level2",
        "sac-kinematic-level3",
        "sac-kinematic-level4",
        "sac-jsbsim-level3",
    ],
)
def test_plain_sb3_evaluate_policy_matches_fdm_explorer_evaluate(stem):
    """SAC.load + evaluate_policy on gym.make(the id its report names) gives the episode
    return that ``fdm-explorer evaluate --model --env`` reports, within the spread (three
    standard errors of the difference of two means over other episodes)."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    path = AGENTS_DIR / f"{stem}.zip"
    report = json.loads(path.with_suffix(".json").read_text())
    env_id, level = report["env_id"], report["config"]["level"]
    n_sb3, n_ours = (8, 16) if "jsbsim" in stem else (10, 40)
    env = Monitor(gym.make(env_id, level=level))
    env.reset(seed=123)
    model = SAC.load(path, device="cpu")
    returns, _ = evaluate_policy(
        model, env, n_eval_episodes=n_sb3, deterministic=True, return_episode_rewards=True
    )
    env.close()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdm_explorer.cli",
            "evaluate",
            "--model",
            str(path),
            "--env",
            env_id,
            "--level",
            str(level),
            "--episodes",
            str(n_ours),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["dynamics"] == ("jsbsim" if "jsbsim" in stem else "kinematic")
    ours = s["episode_return"]
    se = np.std(returns, ddof=1) * np.sqrt(1 / n_sb3 + 1 / n_ours)
    assert abs(np.mean(returns) - ours) <= 3 * se + 1e-6, (returns, ours)
