"""The Gymnasium environment on both back ends: API conformance, episodes, info, metrics,
boundary rules, bad input and edge cases."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
from conftest import DYNAMICS
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import fdm_explorer
from fdm_explorer.config import load_scenario
from fdm_explorer.core.command import ACTION_NAMES
from fdm_explorer.envs.explorer import ExplorerEnv

METRIC_KEYS = (
    "captured",
    "time_to_capture_s",
    "hold_ratio",
    "tracking_success",
    "mean_distance_m",
    "final_distance_m",
    "bha_mean",
    "termination",
)
STEP_INFO_KEYS = ("distance_m", "nz", "ny", "time_s", "in_track")
JSBSIM_STEPS = 30  # JSBSim flies ~600 agent steps/s: keep its episodes short


def short_scenario(duration_s: float):
    """The Explorer scenario with a short episode (tau 0.4 s at level 3)."""
    return load_scenario("explorer").replace(episode={"duration_s": duration_s})


def centre_start(speed: float = 250.0):
    """A UCAV in the middle of the map flying east and a target 2 km north of it."""
    return {
        "ucav_state": ([0.0, 0.0, 3000.0], [speed, 0.0, 0.0]),
        "target_state": ([0.0, 2000.0, 3000.0], [300.0, 0.0, 0.0]),
    }


# ------------------------------------------------------------------ registration, API


def test_import_registers_env():
    assert fdm_explorer.ENV_ID == "fdm_explorer/Explorer-v0"
    assert fdm_explorer.ENV_ID in gym.registry


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_gym_make(dynamics):
    """``gymnasium.make`` with the documented keywords builds the env and steps it."""
    env = gym.make(fdm_explorer.ENV_ID, dynamics=dynamics, level=3, target="random")
    try:
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert env.action_space.shape == (3,)
        assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and isinstance(reward, float)
        assert env.unwrapped.tau_s == 0.4 and env.unwrapped.max_steps == 1000
    finally:
        env.close()


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_gymnasium_check_env(dynamics, make_env):
    check_env(make_env(dynamics=dynamics), skip_close_check=True)


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_sb3_check_env(dynamics, make_env):
    sb3_check_env(make_env(dynamics=dynamics), warn=True)


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_steps_in_spaces_with_info(dynamics, make_env):
    """Every step: obs in the box, finite reward in range, info with distance and load
    factors consistent with the state."""
    env = make_env(dynamics=dynamics)
    env.action_space.seed(1)
    obs, info = env.reset(seed=1)
    assert set(info) >= {"distance_m", "time_s"} and info["time_s"] == 0.0
    for k in range(JSBSIM_STEPS):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert -math.sqrt(3) - 1 <= reward <= 1
        assert all(key in info for key in STEP_INFO_KEYS)
        assert all(math.isfinite(info[key]) for key in ("distance_m", "nz", "ny"))
        s = env.state()
        assert info["distance_m"] == pytest.approx(
            np.linalg.norm(s["target_pos_m"] - s["ucav_pos_m"])
        )
        assert info["time_s"] == pytest.approx((k + 1) * env.tau_s)
        assert info["in_track"] == (info["distance_m"] <= 3000.0)
        if term or trunc:
            break


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_final_step_has_episode_metrics(dynamics, make_env):
    """Truncated after duration / tau steps; only the last step has ``episode_metrics``."""
    env = make_env(dynamics=dynamics, scenario=short_scenario(8.0))
    assert env.max_steps == 20
    env.reset(seed=2, options=centre_start())
    for k in range(env.max_steps):
        _, _, term, trunc, info = env.step(np.zeros(3))
        last = k == env.max_steps - 1
        assert not term and trunc == last and ("episode_metrics" in info) == last
    m = info["episode_metrics"]
    assert all(key in m for key in METRIC_KEYS)
    assert m["termination"] == "time_limit" and m["steps"] == env.max_steps
    assert m["final_distance_m"] == pytest.approx(info["distance_m"])
    assert 0.0 <= m["bha_mean"] <= 1.0 and 0.0 <= m["hold_ratio"] <= 1.0
    assert m["captured"] and m["time_to_capture_s"] == pytest.approx(env.tau_s)  # starts 2 km


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("tau, level, steps", [(1.0, 3, 400), (0.5, 1, 800), (0.25, 4, 1600)])
def test_tau_overrides_level(dynamics, tau, level, steps, make_env):
    """``tau=`` replaces the level's cycle: max steps = 400 / tau."""
    env = make_env(dynamics=dynamics, level=level, tau=tau)
    assert env.tau_s == tau and env.max_steps == steps
    assert env.scenario.episode.level == level


@pytest.mark.parametrize("level, steps", [(1, 400), (2, 500), (3, 1000), (4, 2000)])
def test_level_episode_length(level, steps, make_env):
    """A kinematic episode at each level is truncated after exactly 400 / tau steps."""
    env = make_env(level=level, target="straight")
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(3))
        n += 1
        if term or trunc:
            break
    assert trunc and not term and n == steps
    assert info["time_s"] == pytest.approx(400.0)
    assert info["episode_metrics"]["termination"] == "time_limit"


# ------------------------------------------------------------------ determinism


def rollout(env: ExplorerEnv, seed: int, steps: int):
    env.reset(seed=seed)
    rng = np.random.default_rng(99)
    out = []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3))
        out.append((obs.copy(), r, term, trunc, info))
        if term or trunc:
            break
    return out


def test_same_seed_same_episode(make_env):
    """Kinematic: same seed and actions -> identical observations, rewards and infos."""
    a = rollout(make_env(level=1), 7, 400)
    b = rollout(make_env(level=1), 7, 400)
    c = rollout(make_env(level=1), 8, 400)
    assert len(a) == len(b) == 400
    for (oa, ra, ta, tra, ia), (ob, rb, tb, trb, ib) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert (ra, ta, tra) == (rb, tb, trb)
        assert ia == ib
    assert "episode_metrics" in a[-1][4]
    assert not np.array_equal(a[0][0], c[0][0])


def test_reset_reseeds_same_env(make_env):
    """Resetting one env with the same seed replays the episode (the target too)."""
    env = make_env(level=1)
    a = rollout(env, 3, 50)
    b = rollout(env, 3, 50)
    for (oa, ra, *_), (ob, rb, *_) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


# ------------------------------------------------------------------ boundary rules


# Each face of the map, approached from 30 m inside it at 250 m/s (20 deg climb or dive for
# the altitude faces): (name, start position, start velocity). Every start crosses its face
# within the first one or two agent steps (tau = 0.4 s).
_CLIMB = (250.0 * math.cos(math.radians(20.0)), 250.0 * math.sin(math.radians(20.0)))
FACES = [
    ("+x", [7470.0, 0.0, 3000.0], [250.0, 0.0, 0.0]),
    ("-x", [-7470.0, 0.0, 3000.0], [-250.0, 0.0, 0.0]),
    ("+y", [0.0, 7470.0, 3000.0], [0.0, 250.0, 0.0]),
    ("-y", [0.0, -7470.0, 3000.0], [0.0, -250.0, 0.0]),
    ("h_max", [0.0, 0.0, 7970.0], [_CLIMB[0], 0.0, _CLIMB[1]]),
    ("h_min", [0.0, 0.0, 530.0], [_CLIMB[0], 0.0, -_CLIMB[1]]),
]
FACE_IDS = [f[0] for f in FACES]


@pytest.mark.parametrize(
    "dynamics, boundary", [("kinematic", "terminate"), ("jsbsim", "terminate"), ("jsbsim", None)]
)
@pytest.mark.parametrize("face, pos, vel", FACES, ids=FACE_IDS)
def test_flying_out_of_each_face_terminates(dynamics, boundary, face, pos, vel, make_env):
    """Under ``terminate`` (and always for JSBSim, whose aircraft cannot be clipped: the
    scenario's ``clip`` becomes ``terminate``) leaving the map through any of its six faces
    ends the episode with ``out_of_bounds``, on the step the UCAV is first outside (and not
    before)."""
    env = make_env(dynamics=dynamics, boundary=boundary, target="straight")
    m = env.scenario.map
    env.reset(
        seed=0,
        options={"ucav_state": (pos, vel), "target_state": ([0.0, 0.0, 4000.0], [300.0, 0.0, 0.0])},
    )
    for k in range(4):
        _, _, term, trunc, info = env.step(np.zeros(3))
        p = env.state()["ucav_pos_m"]
        outside = (
            abs(p[0]) > m.half_width_m
            or abs(p[1]) > m.half_width_m
            or not m.h_min_m <= p[2] <= m.h_max_m
        )
        assert term == outside and not trunc, (face, k, p)
        if term:
            break
    assert term, f"never left the map through {face}: {p}"
    assert info["episode_metrics"]["termination"] == "out_of_bounds"


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("face, pos, vel", FACES, ids=FACE_IDS)
def test_flying_along_each_face_inside_does_not_terminate(dynamics, face, pos, vel, make_env):
    """30 m inside a face, flying parallel to it, is inside the map: no termination."""
    env = make_env(dynamics=dynamics, boundary="terminate", target="straight")
    along = [0.0, 250.0, 0.0] if face in ("+x", "-x") else [250.0, 0.0, 0.0]
    env.reset(
        seed=0,
        options={
            "ucav_state": (pos, along),
            "target_state": ([0.0, 0.0, 4000.0], [300.0, 0.0, 0.0]),
        },
    )
    for _ in range(5):
        _, _, term, trunc, _ = env.step(np.zeros(3))
        assert not (term or trunc), (face, env.state()["ucav_pos_m"])


def test_formation_at_exactly_the_capture_distance_is_in_track(make_env):
    """Kinematic: UCAV and target flying the same straight line 3 km (= d_th) apart stay
    exactly d_th apart: in track at every step (reward 1 - d / d_th = 0, the threshold is
    inside), captured at the first step, hold ratio 1."""
    env = make_env(target="straight", scenario=short_scenario(4.0))
    env.reset(
        seed=0,
        options={
            "ucav_state": ([0.0, -1500.0, 4000.0], [300.0, 0.0, 0.0]),
            "target_state": ([0.0, 1500.0, 4000.0], [300.0, 0.0, 0.0]),
        },
    )
    done = False
    while not done:
        _, reward, term, trunc, info = env.step(np.zeros(3))
        done = term or trunc
        assert info["distance_m"] == 3000.0 and info["in_track"] and reward == 0.0
    m = info["episode_metrics"]
    assert m["captured"] and m["time_to_capture_s"] == pytest.approx(env.tau_s)
    assert m["hold_ratio"] == 1.0 and m["tracking_success"]


def test_jsbsim_defaults_to_terminate(make_env):
    assert make_env(dynamics="jsbsim").scenario.map.boundary == "terminate"
    assert make_env(dynamics="kinematic").scenario.map.boundary == "clip"


def test_clip_pins_both_to_same_wall(make_env):
    """UCAV and target flying into the same wall (clip): both stay on it, the observation
    stays finite and the boundary term is -1 there."""
    env = make_env(target="straight")
    hw = env.scenario.map.half_width_m
    env.reset(
        seed=0,
        options={
            "ucav_state": ([hw - 100.0, 0.0, 3000.0], [300.0, 0.0, 0.0]),
            "target_state": ([hw - 50.0, 0.0, 3000.0], [300.0, 0.0, 0.0]),
        },
    )
    for _ in range(5):
        obs, reward, term, trunc, info = env.step(np.array([0.0, 1.0, 0.0]))
        assert not (term or trunc) and np.isfinite(obs).all() and np.isfinite(reward)
        s = env.state()
        for p in (s["ucav_pos_m"], s["target_pos_m"]):
            assert abs(p[0]) <= hw and abs(p[1]) <= hw
    assert s["ucav_pos_m"][0] == hw and s["target_pos_m"][0] == hw
    assert env.sim.task.boundary_term(s["ucav_pos_m"][None, :])[0] == -1.0
    d = info["distance_m"]
    assert reward == pytest.approx((1.0 - d / 3000.0) - 1.0)
    assert obs[6] == pytest.approx(1.0)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_rejected(dynamics, bad, make_env):
    """A NaN/inf action raises ValueError naming the component; nothing is integrated."""
    env = make_env(dynamics=dynamics)
    env.reset(seed=0, options=centre_start())
    before = env.state()
    for j, name in enumerate(ACTION_NAMES):
        a = np.zeros(3, dtype=np.float32)
        a[j] = bad
        with pytest.raises(ValueError, match=name):
            env.step(a)
    after = env.state()
    for key in before:
        np.testing.assert_array_equal(before[key], after[key])
    assert env.sim.step_count[0] == 0


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("shape", [(2,), (4,), (1, 2), (2, 3), ()])
def test_wrong_shape_action_rejected(dynamics, shape, make_env):
    """A mis-shaped action raises ValueError naming its shape; nothing is integrated."""
    env = make_env(dynamics=dynamics)
    env.reset(seed=0, options=centre_start())
    with pytest.raises(ValueError, match=rf"shape {re.escape(str(shape))}"):
        env.step(np.zeros(shape))
    assert env.sim.step_count[0] == 0


def test_out_of_range_action_is_clipped(make_env):
    """An action outside [-1, 1] flies as its clipped value."""
    a, b = make_env(), make_env()
    for env in (a, b):
        env.reset(seed=4)
    oa = a.step(np.array([5.0, -3.0, 0.2]))[0]
    ob = b.step(np.array([1.0, -1.0, 0.2]))[0]
    np.testing.assert_array_equal(oa, ob)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"dynamics": "xplane"}, ["dynamics", "kinematic", "jsbsim"]),
        ({"level": 7}, ["level", "[1, 4]"]),
        ({"tau": -0.1}, ["tau_s", "[0, 60]"]),
        ({"target": "zigzag"}, ["model", "'straight'", "'evasive'"]),
        ({"aircraft": "concorde"}, ["concorde", "paper-ucav", "f16"]),
        ({"scenario": "moon"}, ["moon", "explorer"]),
        ({"boundary": "wrap"}, ["boundary", "'clip'", "'terminate'"]),
        ({"render_mode": "rgb"}, ["render_mode", "'rgb_array'", "'human'"]),
    ],
)
def test_bad_constructor_arguments(kwargs, words):
    """Bad keywords raise one-line ValueErrors naming the field and what is allowed."""
    with pytest.raises(ValueError) as exc:
        gym.make(fdm_explorer.ENV_ID, **kwargs)
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


# ------------------------------------------------------------------ edge cases


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_ucav_on_target(dynamics, make_env):
    """UCAV and target at the same point: no NaN in obs, reward or metrics."""
    env = make_env(dynamics=dynamics, scenario=short_scenario(2.0), target="straight")
    p, v = [0.0, 0.0, 3000.0], [300.0, 0.0, 0.0]
    obs, info = env.reset(seed=0, options={"ucav_state": (p, v), "target_state": (p, v)})
    assert info["distance_m"] < 0.5 and np.isfinite(obs).all()  # JSBSim: geodetic round trip
    np.testing.assert_allclose(obs[:3], 0.0, atol=1e-4)
    done = False
    while not done:
        obs, reward, term, trunc, info = env.step(np.array([0.0, 1.0, 0.0]))
        assert np.isfinite(obs).all() and math.isfinite(reward)
        done = term or trunc
    m = info["episode_metrics"]
    assert all(math.isfinite(m[k]) for k in ("bha_mean", "hold_ratio", "mean_distance_m"))
    assert m["captured"] and m["termination"] == "time_limit"


def test_ucav_on_target_exact_zero_distance(make_env):
    """Kinematic: the same state and the same (zero) motion keep d = 0 exactly; reward 1."""
    env = make_env(target="straight")
    p, v = [0.0, 0.0, 3000.0], [300.0, 0.0, 0.0]
    env.reset(seed=0, options={"ucav_state": (p, v), "target_state": (p, v)})
    obs, reward, _, _, info = env.step(np.zeros(3))
    assert info["distance_m"] == 0.0 and reward == 1.0
    np.testing.assert_array_equal(obs[:6], 0.0)


def test_zero_velocity_ucav(make_env):
    """Kinematic: a UCAV at rest gets finite commands, states and observations."""
    env = make_env(target="straight")
    env.reset(
        seed=0,
        options={
            "ucav_state": ([0.0, 0.0, 3000.0], [0.0, 0.0, 0.0]),
            "target_state": ([1000.0, 0.0, 3000.0], [300.0, 0.0, 0.0]),
        },
    )
    for a in ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [-1.0, 0.5, -1.0]):
        obs, reward, _, _, info = env.step(np.array(a))
        assert np.isfinite(obs).all() and math.isfinite(reward)
        assert math.isfinite(info["nz"]) and math.isfinite(info["ny"])
        assert all(np.isfinite(x).all() for x in env.state().values())


@pytest.mark.parametrize("shape", [(3,), (1, 3)])
def test_reset_options_place_aircraft(shape, make_env):
    env = make_env()
    u = np.array([100.0, -200.0, 3000.0]).reshape(shape)
    t = np.array([1100.0, -200.0, 3000.0]).reshape(shape)
    v = np.array([300.0, 0.0, 0.0]).reshape(shape)
    _, info = env.reset(seed=0, options={"ucav_state": (u, v), "target_state": (t, v)})
    s = env.state()
    np.testing.assert_allclose(s["ucav_pos_m"], u.ravel())
    np.testing.assert_allclose(s["target_pos_m"], t.ravel())
    assert info["distance_m"] == pytest.approx(1000.0)


def test_random_starts_inside_spawn_box(make_env):
    """Random resets place both aircraft off the faces by the spawn margin, level, with
    the UCAV at v_max and the target at its speed."""
    env = make_env()
    m = env.scenario.map
    for seed in range(20):
        env.reset(seed=seed)
        s = env.state()
        for p in (s["ucav_pos_m"], s["target_pos_m"]):
            assert (np.abs(p[:2]) <= m.half_width_m - m.spawn_margin_m).all()
            assert m.h_min_m + m.spawn_margin_m <= p[2] <= m.h_max_m - m.spawn_margin_m
        assert np.linalg.norm(s["ucav_vel_mps"]) == pytest.approx(env.profile.v_max_mps)
        assert np.linalg.norm(s["target_vel_mps"]) == pytest.approx(300.0)
        assert s["ucav_vel_mps"][2] == 0.0


@pytest.mark.parametrize("kwargs", [{"aircraft": 5}, {"scenario": 42}])
def test_wrongly_typed_names_one_line(kwargs):
    with pytest.raises(ValueError) as exc:
        gym.make(fdm_explorer.ENV_ID, **kwargs)
    assert "\n" not in str(exc.value) and "TOML path" in str(exc.value)


def test_non_numeric_action_names_the_action(make_env):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action = .* is not an array of numbers"):
        env.step(np.array(["a", "b", "c"]))
