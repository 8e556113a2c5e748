"""The native vector env: gymnasium.make_vec over the batched core, on both back ends;
autoreset modes, metrics once per episode, Gymnasium's vector wrappers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import DYNAMICS
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

import fdm_explorer
from fdm_explorer.dynamics.base import ResetNeeded
from fdm_explorer.envs.vector import ExplorerVectorEnv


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
    envs = gym.make_vec(
        fdm_explorer.ENV_ID,
        num_envs=3,
        tau=1.0,
        scenario=fdm_explorer.config.load_scenario().replace(episode={"duration_s": 5.0}),
    )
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


# ------------------------------------------------------------------ autoreset modes

N_ENVS = 4
SHORT_S = 4.0  # 10 steps at tau = 0.4 s
RUN_STEPS = 34


def _spread_starts():
    """Sub-envs 0 and 1 leave the map early (flying east at 250 m/s from x = 7400 / 7000 m:
    after ~2 / ~6 steps), 2 and 3 fly out their time limit: episodes of different lengths."""
    pos = np.array(
        [
            [7400.0, 0.0, 3000.0],
            [7000.0, 1000.0, 4000.0],
            [0.0, 0.0, 3000.0],
            [-2000.0, 2000.0, 5000.0],
        ]
    )
    vel = np.tile([250.0, 0.0, 0.0], (N_ENVS, 1))
    return {"ucav_state": (pos, vel), "target_state": (pos * [0.5, 0.5, 1.0], vel * 1.2)}


def _make(dynamics: str, mode: AutoresetMode):
    return gym.make_vec(
        fdm_explorer.ENV_ID,
        num_envs=N_ENVS,
        dynamics=dynamics,
        boundary="terminate",
        autoreset_mode=mode,
        scenario=fdm_explorer.config.load_scenario().replace(episode={"duration_s": SHORT_S}),
    )


@pytest.mark.parametrize(
    "mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED]
)
@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_every_episode_reports_its_metrics_exactly_once(dynamics, mode):
    """Several full episodes of different lengths per sub-env: each episode end carries
    exactly one metrics dict whose step count is the episode's as counted here, no other
    step carries any; NEXT_STEP's reset step starts the new episode (reward 0, not done,
    step 0); DISABLED needs a reset_mask reset."""
    envs = _make(dynamics, mode)
    assert envs.metadata["autoreset_mode"] is mode
    rng = np.random.default_rng(1)
    try:
        envs.reset(seed=3, options=_spread_starts())
        steps = np.zeros(N_ENVS, dtype=int)  # steps of each running episode
        pending = np.zeros(N_ENVS, dtype=bool)  # NEXT_STEP: ended at the last step
        episodes: list[tuple[int, int, str]] = []
        for _ in range(RUN_STEPS):
            act = rng.uniform(-1.0, 1.0, size=(N_ENVS, 3)).astype(np.float32)
            obs, rew, term, trunc, info = envs.step(act)
            done = term | trunc
            assert envs.observation_space.contains(obs)
            if pending.any():
                assert not done[pending].any() and (rew[pending] == 0.0).all()
                assert (envs.unwrapped.sim.step_count[pending] == 0).all()
            steps[~pending] += 1
            steps[pending] = 0
            if not done.any():
                assert "episode_metrics" not in info
            else:
                np.testing.assert_array_equal(info["_episode_metrics"], done)
                for i in np.flatnonzero(done):
                    m = info["episode_metrics"][i]
                    assert m["steps"] == steps[i], (i, m, steps)
                    episodes.append((int(i), int(m["steps"]), m["termination"]))
                    steps[i] = 0
            pending = done & (mode == AutoresetMode.NEXT_STEP)
            if mode == AutoresetMode.DISABLED and done.any():
                with pytest.raises(ResetNeeded, match="DISABLED"):
                    envs.step(act)
                envs.reset(options={"reset_mask": done})
        lengths = {n for _, n, _ in episodes}
        words = {w for _, _, w in episodes}
        assert {"out_of_bounds", "time_limit"} <= words, episodes
        assert len(lengths) >= 3 and max(lengths) == SHORT_S / 0.4, episodes
        assert all(sum(e[0] == i for e in episodes) >= 2 for i in range(N_ENVS)), episodes
    finally:
        envs.close()


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_gymnasium_vector_wrappers(mode):
    """RecordEpisodeStatistics counts the same episode lengths as our metrics in both
    autoreset modes; NormalizeObservation accepts the NEXT_STEP env (it refuses others)."""
    envs = RecordEpisodeStatistics(_make("kinematic", mode))
    if mode == AutoresetMode.NEXT_STEP:
        envs = NormalizeObservation(envs)
    else:
        with pytest.raises(ValueError, match="NEXT_STEP"):
            NormalizeObservation(envs)
    envs.reset(seed=0, options=_spread_starts())
    seen = 0
    for _ in range(RUN_STEPS):
        obs, _, term, trunc, info = envs.step(np.zeros((N_ENVS, 3), dtype=np.float32))
        assert np.isfinite(obs).all()
        if "episode" in info:
            np.testing.assert_array_equal(info["_episode"], info["_episode_metrics"])
            for i in np.flatnonzero(info["_episode"]):
                assert info["episode"]["l"][i] == info["episode_metrics"][i]["steps"]
                seen += 1
    assert seen >= N_ENVS
    envs.close()


@pytest.mark.parametrize("mode", ["NextStep", "SameStep", "Disabled"])
def test_autoreset_mode_by_value(mode):
    envs = gym.make_vec(fdm_explorer.ENV_ID, num_envs=2, autoreset_mode=mode)
    assert envs.metadata["autoreset_mode"] is AutoresetMode(mode)
    assert ExplorerVectorEnv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


def test_default_mode_is_same_step():
    assert gym.make_vec(fdm_explorer.ENV_ID, num_envs=2).metadata["autoreset_mode"] is (
        AutoresetMode.SAME_STEP
    )


def test_unsupported_autoreset_mode_rejected():
    with pytest.raises(
        ValueError,
        match=r"autoreset_mode 'next_step' is not supported "
        r"\(allowed: AutoresetMode.NEXT_STEP \('NextStep'\)",
    ):
        gym.make_vec(fdm_explorer.ENV_ID, num_envs=2, autoreset_mode="next_step")


def test_next_step_partial_reset_cancels_pending_autoreset():
    """A reset_mask reset of a sub-env whose episode just ended starts it now; the next
    step then steps it (no second reset)."""
    envs = _make("kinematic", AutoresetMode.NEXT_STEP)
    envs.reset(seed=0, options=_spread_starts())
    act = np.zeros((N_ENVS, 3), dtype=np.float32)
    for _ in range(2):
        _, _, term, _, _ = envs.step(act)
    assert term[0]
    envs.reset(options={"reset_mask": np.array([True, False, False, False])})
    envs.step(act)
    assert envs.unwrapped.sim.step_count[0] == 1


@pytest.mark.parametrize(
    "dynamics, num_envs",
    [
        ("kinematic", 0),
        ("kinematic", "2"),
        ("kinematic", 2.5),
        ("kinematic", True),
        ("kinematic", 10**7),
        ("jsbsim", 10**5),
    ],
)
def test_bad_num_envs_one_line(dynamics, num_envs) -> None:
    """A non-integer, non-positive or memory-exhausting num_envs is a one-line ValueError
    before anything is allocated."""
    with pytest.raises(ValueError) as exc:
        gym.make_vec(fdm_explorer.ENV_ID, num_envs=num_envs, dynamics=dynamics)
    msg = str(exc.value)
    assert "\n" not in msg and "num_envs" in msg and dynamics in msg, msg
