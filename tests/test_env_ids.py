"""The registered ids (fdm_explorer.envs.ids): one per task, each giving the observation
its shipped agent expects; kwargs that contradict a fixed id, and an agent flown on
another layout, are refused in one line naming the id to use."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fdm_explorer
from fdm_explorer.config import load_scenario
from fdm_explorer.policies.agents import AGENTS_DIR, agent_env_id, load_policy

#: id -> (back end, observation size) it gives
EXPECTED = {
    fdm_explorer.ENV_ID: ("kinematic", 12),
    fdm_explorer.F16_ID: ("jsbsim", 19),
    fdm_explorer.F16_TWIN_ID: ("kinematic", 19),
}


def short(name: str, seconds: float = 4.0):
    return load_scenario(name).replace(episode={"duration_s": seconds})


@pytest.mark.parametrize("env_id", fdm_explorer.ENV_IDS)
def test_each_id_is_registered_and_gives_its_task(env_id):
    env = gym.make(env_id)
    try:
        dynamics, size = EXPECTED[env_id]
        assert env.unwrapped.sim.dynamics_name == dynamics
        assert env.observation_space.shape == (size,)
        assert env.reset(seed=0)[0].shape == (size,)
        assert gym.make_vec(env_id, num_envs=2).single_observation_space.shape == (size,)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", fdm_explorer.ENV_IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_on_every_id(env_id, render_mode):
    scenario = "explorer" if env_id == fdm_explorer.ENV_ID else "explorer-f16"
    env = gym.make(env_id, scenario=short(scenario), render_mode=render_mode)
    try:
        check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


@pytest.mark.parametrize(
    "env_id, kwargs, words",
    [
        (
            fdm_explorer.F16_ID,
            {"dynamics": "kinematic"},
            ["ExplorerF16-v0", "dynamics='kinematic'", "use fdm_explorer/ExplorerF16Twin-v0"],
        ),
        (
            fdm_explorer.F16_TWIN_ID,
            {"dynamics": "jsbsim"},
            ["ExplorerF16Twin-v0", "dynamics='jsbsim'", "use fdm_explorer/ExplorerF16-v0"],
        ),
        (
            fdm_explorer.F16_TWIN_ID,
            {"scenario": "explorer"},
            ["ExplorerF16Twin-v0", "'paper'", "use fdm_explorer/Explorer-v0"],
        ),
        (
            fdm_explorer.F16_ID,
            {"scenario": "explorer"},
            ["ExplorerF16-v0", "'paper'", "use fdm_explorer/Explorer-v0"],
        ),
    ],
)
def test_kwargs_that_contradict_an_id_are_refused_in_one_line(env_id, kwargs, words):
    with pytest.raises(ValueError) as exc:
        gym.make(env_id, **kwargs)
    text = str(exc.value)
    assert "\n" not in text and all(w in text for w in words), text


def test_fixed_ids_take_the_other_arguments():
    env = gym.make(fdm_explorer.F16_TWIN_ID, level=4, target="straight")
    assert env.unwrapped.tau_s == pytest.approx(0.2)
    assert env.unwrapped.scenario.target.model == "straight"


@pytest.mark.parametrize(
    "stem, env_id",
    [
        ("sac-kinematic-level1", fdm_explorer.ENV_ID),
        ("sac-kinematic-level3", fdm_explorer.ENV_ID),
        ("sac-jsbsim-level3", fdm_explorer.F16_ID),
    ],
)
def test_each_shipped_agent_names_its_id_and_fits_it(stem, env_id):
    report = json.loads((AGENTS_DIR / f"{stem}.json").read_text())
    assert report["env_id"] == env_id
    path = AGENTS_DIR / f"{stem}.zip"
    assert agent_env_id(path) == env_id
    policy = load_policy(path, env=env_id)
    assert policy.env_id == env_id
    assert policy.obs_size == EXPECTED[env_id][1]


def test_an_agent_on_the_wrong_layout_is_refused_naming_its_id():
    path = AGENTS_DIR / "sac-jsbsim-level3.zip"
    wrong = gym.make(fdm_explorer.ENV_ID, dynamics="jsbsim")
    try:
        with pytest.raises(ValueError) as exc:
            load_policy(path, env=wrong)
    finally:
        wrong.close()
    text = str(exc.value)
    assert "\n" not in text and "takes 19" in text and "gives 12" in text
    assert "gymnasium.make('fdm_explorer/ExplorerF16-v0')" in text
    policy = load_policy(path)
    with pytest.raises(ValueError, match="ExplorerF16-v0"):
        policy.act(np.zeros(12, np.float32))
    with pytest.raises(
        ValueError, match="make its env with gymnasium.make\\('fdm_explorer/Explorer-v0'\\)"
    ):
        load_policy(AGENTS_DIR / "sac-kinematic-level3.zip", env=fdm_explorer.F16_TWIN_ID)


def test_cli_env_flag_and_its_refusals(capsys):
    from fdm_explorer.cli import main

    rc = main(
        [
            "evaluate",
            "--model",
            str(AGENTS_DIR / "sac-jsbsim-level3.zip"),
            "--episodes",
            "1",
            "--env",
            fdm_explorer.F16_TWIN_ID,
            "--json",
        ]
    )
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["dynamics"], s["scenario"]) == ("kinematic", "explorer-f16")
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "pursuit",
                "--env",
                fdm_explorer.F16_ID,
                "--dynamics",
                "kinematic",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "use fdm_explorer/ExplorerF16Twin-v0" in err
    assert (
        main(
            [
                "evaluate",
                "--model",
                str(AGENTS_DIR / "sac-jsbsim-level3.zip"),
                "--env",
                fdm_explorer.ENV_ID,
                "--episodes",
                "1",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "fdm_explorer/ExplorerF16Twin-v0" in err
