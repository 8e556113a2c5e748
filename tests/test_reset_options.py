"""reset(options=...) validation and the step-order errors, single and vector env, both
back ends: bad options fail with one line before anything changes; stepping before
reset() or after an episode's end raises ResetNeeded."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import DYNAMICS

import fdm_explorer
from fdm_explorer.config import load_scenario
from fdm_explorer.dynamics.base import ResetNeeded
from fdm_explorer.envs.explorer import ExplorerEnv
from fdm_explorer.sim.engine import TrackingSim

P0, V0 = [0.0, 0.0, 3000.0], [300.0, 0.0, 0.0]  # every back end and the target fly it
T0 = [0.0, 2000.0, 3000.0]


def short_scenario(duration_s: float):
    return load_scenario("explorer").replace(episode={"duration_s": duration_s})


# Options that must be rejected, with the words the one-line message must contain.
BAD_OPTIONS = [
    ({"ucav_stat": (P0, V0)}, ["unknown reset option 'ucav_stat'", "ucav_state", "target_state"]),
    ({"ucav_state": ([0.0, math.nan, 3000.0], V0)}, ["'ucav_state'", "pos_m", "nan", "finite"]),
    ({"ucav_state": (P0, [250.0, math.inf, 0.0])}, ["'ucav_state'", "vel_mps", "inf", "finite"]),
    ({"target_state": (T0, [-math.inf, 0.0, 0.0])}, ["'target_state'", "vel_mps", "-inf"]),
    (
        {"ucav_state": ([7500.5, 0.0, 3000.0], V0)},
        ["'ucav_state'", "(7500.5, 0, 3000)", "outside the map", "[-7500, 7500]", "[500, 8000]"],
    ),
    ({"ucav_state": ([0.0, -7600.0, 3000.0], V0)}, ["'ucav_state'", "-7600", "outside"]),
    ({"ucav_state": ([0.0, 0.0, 499.0], V0)}, ["'ucav_state'", "499", "[500, 8000]"]),
    ({"target_state": ([0.0, 0.0, 8000.5], V0)}, ["'target_state'", "8000.5", "outside"]),
    ({"ucav_state": ([0.0, 0.0], V0)}, ["'ucav_state'", "pos_m", "shape (2,)", "(3,)"]),
    ({"target_state": (T0, np.zeros((2, 3)))}, ["'target_state'", "vel_mps", "shape (2, 3)"]),
    ({"ucav_state": P0}, ["'ucav_state'", "pair (pos_m, vel_mps)"]),
    ({"ucav_state": ("east", V0)}, ["'ucav_state'", "pos_m", "'east'", "array of numbers"]),
    # the target holds its speed (300 m/s): another start speed would be replaced silently
    (
        {"target_state": (T0, [250.0, 0.0, 0.0])},
        ["'target_state'", "250 m/s", "'random' target flies at 300 m/s"],
    ),
    ({"target_state": (T0, [0.0, 0.0, 0.0])}, ["'target_state'", "speed 0 m/s"]),
    ({"ucav_state": (P0, [500.0, 0.0, 0.0])}, ["'ucav_state'", "500 m/s", "v_max_mps"]),
]


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("options, words", BAD_OPTIONS)
def test_bad_reset_option_one_line_error(dynamics, options, words, make_env):
    env = make_env(dynamics=dynamics)
    with pytest.raises(ValueError) as err:
        env.reset(seed=0, options=options)
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_kinematic_ucav_start_speed_within_the_profile(make_env):
    """The point mass may start anywhere in [v_min, v_max] (0 to 300 m/s for the paper's
    UCAV: at rest too) but not faster, which the speed clamp would cut silently."""
    env = make_env()
    for speed in (0.0, 120.0, 300.0):
        env.reset(seed=0, options={"ucav_state": (P0, [0.0, speed, 0.0])})
        assert np.linalg.norm(env.state()["ucav_vel_mps"]) == pytest.approx(speed)
    with pytest.raises(ValueError, match=r"301 m/s .* \[0, 300\] m/s"):
        env.reset(seed=0, options={"ucav_state": (P0, [0.0, 301.0, 0.0])})


def test_options_must_be_a_mapping(make_env):
    with pytest.raises(ValueError, match="reset options = .* must be a dict"):
        make_env().reset(options=[("ucav_state", (P0, V0))])


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_map_faces_are_inclusive(dynamics, make_env):
    """A start on the map's corner faces is accepted (both back ends)."""
    env = make_env(dynamics=dynamics)
    hw = env.scenario.map.half_width_m
    for pos, vel in (
        ([hw, -hw, 500.0], [-240.0, 180.0, 0.0]),
        ([-hw, hw, 8000.0], [240.0, -180.0, 0.0]),
    ):
        env.reset(seed=0, options={"ucav_state": (pos, vel), "target_state": (pos, vel)})
        np.testing.assert_allclose(env.state()["ucav_pos_m"], pos, atol=0.5)
        np.testing.assert_array_equal(env.state()["target_pos_m"], pos)


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_rejected_reset_leaves_env_as_it_was(dynamics, make_env):
    """A rejected reset (even with a new seed) changes nothing: a twin env that never saw
    it flies on identically."""
    a, b = make_env(dynamics=dynamics), make_env(dynamics=dynamics)
    act = np.array([0.3, -0.2, 0.5], dtype=np.float32)
    for env in (a, b):
        env.reset(seed=5)
        env.step(act)
    before = a.state()
    bad = {"ucav_state": (P0, V0), "target_state": ([0.0, 0.0, 9000.0], V0)}
    with pytest.raises(ValueError, match="target_state"):
        a.reset(seed=99, options=bad)
    for key, value in a.state().items():
        np.testing.assert_array_equal(value, before[key])
    assert a.sim.step_count[0] == 1
    assert a.np_random.bit_generator.state == b.np_random.bit_generator.state  # not reseeded
    for _ in range(3):
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])  # same draws next episode


@pytest.mark.parametrize("speed", [100.0, 450.0])
def test_jsbsim_start_speed_outside_envelope_names_the_option(speed, make_env):
    env = make_env(dynamics="jsbsim")
    with pytest.raises(ValueError) as err:
        env.reset(options={"ucav_state": (P0, [speed, 0.0, 0.0])})
    msg = str(err.value)
    assert "\n" not in msg and "'ucav_state'" in msg and f"speed {speed:g} m/s" in msg
    assert "[120, 400]" in msg


@pytest.mark.parametrize(
    "change, words",
    [
        ({"map": {"h_max_m": 20000.0}}, ["start heights [1000, 19500] m", "15240"]),
        ({"origin": {"ground_alt_m": 9000.0}}, ["start heights [1000, 7500] m", "(6, 6240]"]),
    ],
)
def test_jsbsim_scenario_band_above_ceiling_fails_at_construction(change, words):
    """A spawn band the F-16 cannot start in (its ceiling is an altitude above sea level)
    fails when the env is built."""
    with pytest.raises(ValueError) as err:
        ExplorerEnv(dynamics="jsbsim", scenario=load_scenario("explorer").replace(**change))
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


# ------------------------------------------------------------------ step order


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_step_before_reset_raises(dynamics, make_env):
    env = make_env(dynamics=dynamics)
    with pytest.raises(ResetNeeded, match=r"before reset\(\): call reset\(\) first"):
        env.step(np.zeros(3))
    with pytest.raises(gym.error.ResetNeeded):  # also Gymnasium's own exception
        env.step(np.zeros(3))
    env.reset(seed=0)
    env.step(np.zeros(3))


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_step_after_episode_end_raises_until_reset(dynamics, make_env):
    env = make_env(dynamics=dynamics, scenario=short_scenario(0.8))  # 2 steps
    env.reset(seed=0, options={"ucav_state": (P0, V0), "target_state": (T0, V0)})
    for _ in range(2):
        *_, trunc, info = env.step(np.zeros(3))
    assert trunc and "episode_metrics" in info
    with pytest.raises(ValueError, match=r"episode has ended: call reset\(\)"):
        env.step(np.zeros(3))
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(3))
    env.reset(seed=1)
    *_, trunc, info = env.step(np.zeros(3))
    assert not trunc and info["time_s"] == pytest.approx(0.4)


def test_step_after_end_raises_through_gym_make():
    """gym.make's wrappers leave our step-after-end error to us: it still raises."""
    env = gym.make(fdm_explorer.ENV_ID, scenario=short_scenario(0.4))
    try:
        with pytest.raises(gym.error.ResetNeeded):  # (OrderEnforcing's)
            env.step(np.zeros(3, dtype=np.float32))
        env.reset(seed=0)
        assert env.step(np.zeros(3, dtype=np.float32))[3]
        with pytest.raises(ResetNeeded, match="episode has ended"):
            env.step(np.zeros(3, dtype=np.float32))
    finally:
        env.close()


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_tracking_sim_step_before_reset_raises(dynamics, scenario):
    from fdm_explorer.config import load_aircraft

    profile = load_aircraft("f16" if dynamics == "jsbsim" else "paper-ucav")
    sc = scenario.replace(map={"boundary": "terminate"})
    sim = TrackingSim(sc, profile, dynamics, 2)
    with pytest.raises(ResetNeeded, match=r"episodes \[0, 1\] were never reset"):
        sim.step(np.zeros((2, 3)))
    sim.reset(np.random.default_rng(0), np.array([False, True]))
    with pytest.raises(ResetNeeded, match=r"episodes \[0\] were never reset"):
        sim.step(np.zeros((2, 3)))
    sim.reset(mask=np.array([True, False]))
    assert not sim.step(np.zeros((2, 3))).terminated.any()


# ------------------------------------------------------------------ vector env


def _vec(dynamics: str, n: int = 3, **kwargs):
    return gym.make_vec(fdm_explorer.ENV_ID, num_envs=n, dynamics=dynamics, **kwargs)


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_vector_reset_options_place_and_partial_reset(dynamics):
    """ucav_state/target_state with (n, 3) arrays place every sub-env; with a reset_mask,
    (k, 3) or (n, 3) arrays place only the masked ones and the others fly on untouched."""
    envs = _vec(dynamics)
    try:
        sim = envs.unwrapped.sim
        pos = np.array([[0.0, 0.0, 3000.0], [1000.0, 0.0, 4000.0], [0.0, -1000.0, 5000.0]])
        vel = np.tile(V0, (3, 1))
        tgt = pos + [0.0, 1500.0, 0.0]
        _, info = envs.reset(seed=0, options={"ucav_state": (pos, vel), "target_state": (tgt, vel)})
        np.testing.assert_allclose(sim.ucav.pos_m, pos, atol=0.5)
        np.testing.assert_allclose(info["distance_m"], 1500.0, atol=0.5)
        envs.step(np.zeros((3, 3), dtype=np.float32))
        mask = np.array([False, True, False])
        for form in (pos[1:2] + 100.0, pos + 100.0):  # (k, 3) and (n, 3)
            others = sim.ucav.pos_m[~mask].copy()
            options = {"reset_mask": mask, "ucav_state": (form, vel[: len(form)])}
            obs, info = envs.reset(options=options)
            assert set(options) == {"reset_mask", "ucav_state"}  # caller's dict untouched
            np.testing.assert_allclose(sim.ucav.pos_m[1], pos[1] + 100.0, atol=0.5)
            np.testing.assert_array_equal(sim.ucav.pos_m[~mask], others)
            assert sim.step_count.tolist() == [1, 0, 1] and obs.shape == (3, 12)
    finally:
        envs.close()


@pytest.mark.parametrize(
    "options, words",
    [
        ({"seed": 3}, ["unknown reset option 'seed'", "reset_mask", "ucav_state"]),
        ({"reset_mask": [True, False, True]}, ["'reset_mask'", "numpy bool array", "(3,)", "list"]),
        ({"reset_mask": np.array([1, 0, 1])}, ["'reset_mask'", "dtype int64"]),
        ({"reset_mask": np.array([True, False])}, ["'reset_mask'", "shape (2,)"]),
        ({"reset_mask": np.zeros(3, dtype=bool)}, ["'reset_mask'", "at least one True"]),
        (
            {"ucav_state": (np.zeros((2, 3)) + P0, np.zeros((2, 3)) + V0)},
            ["'ucav_state'", "shape (2, 3)", "(3, 3)"],
        ),
        (
            {
                "reset_mask": np.array([True, False, True]),
                "target_state": (np.array([P0, [0.0, 0.0, 9000.0]]), np.array([V0, V0])),
            },
            ["'target_state'", "episode 2", "9000", "outside the map"],
        ),
    ],
)
@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_vector_bad_reset_options_rejected_and_nothing_changes(dynamics, options, words):
    envs = _vec(dynamics)
    try:
        envs.reset(seed=0)
        envs.step(np.zeros((3, 3), dtype=np.float32))
        sim = envs.unwrapped.sim
        before = (sim.ucav.pos_m.copy(), sim.target.pos_m.copy(), sim.step_count.copy())
        with pytest.raises(ValueError) as err:
            envs.reset(seed=1, options=options)
        msg = str(err.value)
        assert "\n" not in msg and all(w in msg for w in words), msg
        for a, b in zip(before, (sim.ucav.pos_m, sim.target.pos_m, sim.step_count), strict=True):
            np.testing.assert_array_equal(a, b)
    finally:
        envs.close()


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_vector_step_before_reset_raises(dynamics):
    envs = _vec(dynamics, n=2)
    try:
        with pytest.raises(ResetNeeded, match=r"sub-environments \[0, 1\] were never reset"):
            envs.step(np.zeros((2, 3), dtype=np.float32))
        envs.reset(seed=0)
        envs.step(np.zeros((2, 3), dtype=np.float32))
    finally:
        envs.close()


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_vector_rejected_reset_keeps_the_random_stream(dynamics):
    """A rejected reset with a new seed neither reseeds nor draws: the next reset draws
    what a twin that never saw it draws."""
    a, b = _vec(dynamics, n=2), _vec(dynamics, n=2)
    try:
        for envs in (a, b):
            envs.reset(seed=4)
        with pytest.raises(ValueError, match="target_state"):
            a.reset(
                seed=1,
                options={"target_state": (np.array([P0, [0.0, 0.0, 0.0]]), np.array([V0, V0]))},
            )
        np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    finally:
        a.close()
        b.close()


def test_tracking_sim_rejected_reset_keeps_its_generator(scenario, profile):
    sim = TrackingSim(scenario, profile, "kinematic", 1)
    sim.reset(np.random.default_rng(0))
    mine = sim.rngs[0]
    state = mine.bit_generator.state
    with pytest.raises(ValueError, match="ucav_state"):
        sim.reset(np.random.default_rng(1), ucav_state=([0.0, 0.0, 0.0], V0))
    assert sim.rngs[0] is mine and mine.bit_generator.state == state


def test_a_float32_target_velocity_of_the_right_speed_is_accepted_and_rescaled(make_env):
    """A target start velocity built in float32 (norm 300 m/s to ~1e-7) is accepted and
    flown at the target's exact speed; 1e-5 off is still refused, naming the tolerance."""
    env = make_env()
    v32 = (np.array([0.6, 0.8, 0.0], dtype=np.float32) * np.float32(300.0)).astype(np.float32)
    v32[0] = np.nextafter(v32[0], np.float32(1e9))  # a float32 rounding off 300
    assert np.linalg.norm(v32.astype(float)) != 300.0
    env.reset(seed=0, options={"target_state": (T0, v32)})
    assert np.linalg.norm(env.state()["target_vel_mps"]) == pytest.approx(300.0, rel=1e-15)
    with pytest.raises(ValueError, match=r"within a relative 1e-06"):
        env.reset(seed=0, options={"target_state": (T0, [0.0, 300.0 * (1 + 1e-5), 0.0])})
