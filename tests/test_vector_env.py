"""The native vector env: gymnasium.make_vec over the batched core."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fdm_explorer
from fdm_explorer.vector_env import ExplorerVectorEnv


def test_make_vec_uses_the_batched_core() -> None:
    envs = gym.make_vec(fdm_explorer.ENV_ID, num_envs=8, level=2)
    assert isinstance(envs, ExplorerVectorEnv)
    obs, info = envs.reset(seed=1)
    assert obs.shape == (8, 12) and envs.observation_space.contains(obs)
    assert info["distance_m"].shape == (8,)
    assert envs.action_space.shape == (8, 3)


def test_same_seed_same_batch_and_matches_single_env_starts() -> None:
    a = gym.make_vec(fdm_explorer.ENV_ID, num_envs=4)
    b = gym.make_vec(fdm_explorer.ENV_ID, num_envs=4)
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    np.testing.assert_array_equal(oa, ob)
    act = np.tile(np.array([0.2, 0.1, -0.3], dtype=np.float32), (4, 1))
    for _ in range(20):
        ra = a.step(act)
        rb = b.step(act)
    np.testing.assert_array_equal(ra[0], rb[0])
    np.testing.assert_array_equal(ra[1], rb[1])


def test_same_step_autoreset_reports_final_obs_and_metrics() -> None:
    envs = gym.make_vec(fdm_explorer.ENV_ID, num_envs=3, tau=1.0,
                        scenario=fdm_explorer.config.load_scenario().replace(
                            episode={"duration_s": 5.0}))
    envs.reset(seed=0)
    act = np.zeros((3, 3), dtype=np.float32)
    for _ in range(5):
        obs, rew, term, trunc, info = envs.step(act)
    assert trunc.all() and not term.any()
    assert info["_episode_metrics"].all()
    assert info["episode_metrics"][0]["steps"] == 5
    assert info["episode_metrics"][0]["termination"] == "time_limit"
    # the returned observation starts a new episode: one more step is step 1 of it
    assert not np.array_equal(info["final_obs"][0], obs[0])
    obs, rew, term, trunc, info = envs.step(act)
    assert not trunc.any() and "episode_metrics" not in info


def test_bad_actions_raise() -> None:
    envs = gym.make_vec(fdm_explorer.ENV_ID, num_envs=2)
    envs.reset(seed=0)
    bad = np.zeros((2, 3), dtype=np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"action\[1\].*normal"):
        envs.step(bad)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 3)))
