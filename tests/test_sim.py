"""The batched simulation's own rules: BHA timing, the map faces under ``clip`` seen
through the environment, and the random reference's time on the faces."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer.config import load_scenario
from fdm_explorer.core.command import AccelerationCommand
from fdm_explorer.evaluation.runner import evaluate
from fdm_explorer.sim.task import TrackingTask


def one_step_episode(make_env, ucav, target, action):
    """Metrics of an episode of exactly one step."""
    sc = load_scenario("explorer").replace(episode={"duration_s": 0.4})
    env = make_env(scenario=sc, target="straight")
    env.reset(seed=0, options={"ucav_state": ucav, "target_state": target})
    *_, trunc, info = env.step(np.asarray(action, dtype=np.float32))
    assert trunc
    return info["episode_metrics"]


def test_bha_uses_the_line_of_sight_after_the_move(make_env):
    """A target 200 m ahead, head-on at 300 m/s: the UCAV's forward command points at it
    before the move and away from it after the move (they pass). The authors' BHA is the
    one after: 1 (away). A target far ahead gives 0 (toward)."""
    east, west = [300.0, 0.0, 0.0], [-300.0, 0.0, 0.0]
    ucav = ([0.0, 0.0, 3000.0], east)
    passed = one_step_episode(make_env, ucav, ([200.0, 0.0, 3000.0], west), [0.0, 1.0, 0.0])
    assert passed["bha_mean"] == pytest.approx(1.0, abs=1e-3)  # (Earth curvature)
    ahead = one_step_episode(make_env, ucav, ([2000.0, 0.0, 3000.0], west), [0.0, 1.0, 0.0])
    assert ahead["bha_mean"] == pytest.approx(0.0, abs=1e-3)


FACES = [  # (UCAV start 100 m inside a face, velocity 45 deg into it)
    ([7400.0, 0.0, 4000.0], [212.0, 212.0, 0.0]),
    ([-7400.0, 0.0, 4000.0], [-212.0, -212.0, 0.0]),
    ([0.0, 7400.0, 4000.0], [-212.0, 212.0, 0.0]),
    ([0.0, -7400.0, 4000.0], [212.0, -212.0, 0.0]),
    ([0.0, 0.0, 7900.0], [212.0, 0.0, 212.0]),
    ([0.0, 0.0, 600.0], [0.0, 212.0, -212.0]),
]


@pytest.mark.parametrize("start, vel", FACES)
def test_ucav_leaves_each_face_within_one_cycle(start, vel, make_env):
    """Through the environment (clip rule): a UCAV flown into a face reaches it and stays
    on it while it flies straight; once the policy turns it away at full command it is off
    the face after one cycle and keeps opening from it."""
    env = make_env(target="straight")
    task: TrackingTask = env.sim.task
    env.reset(
        seed=0,
        options={
            "ucav_state": (start, vel),
            "target_state": ([0.0, 0.0, 4000.0], [300.0, 0.0, 0.0]),
        },
    )
    face = int(np.argmin(task.face_distances(np.array([start]))[0]))
    for k in range(4):
        env.step(np.zeros(3, dtype=np.float32))
        gap = task.face_distances(env.state()["ucav_pos_m"][None, :])[0, face]
        # 100 m at 150 m/s across the face; a straight path then rises above the floor's
        # sphere by ~y^2 / 2R (millimetres)
        assert (gap == pytest.approx(0.0, abs=0.01)) == (k >= 1), (k, gap)
    inward = np.zeros(3)
    inward[face // 2] = 1.0 if face % 2 else -1.0  # faces: x+, x-, y+, y-, floor, ceiling
    if face >= 4:
        inward[2] = 1.0 if face == 4 else -1.0
    cmd = AccelerationCommand(env.profile.n_f, env.profile.n_g)
    gaps = []
    for _ in range(3):
        vel_now = env.state()["ucav_vel_mps"][None, :]
        action = cmd.to_action(inward[None, :] * 1e3, vel_now, keep_turn_direction=True)[0]
        _, reward, term, trunc, _ = env.step(action.astype(np.float32))
        gaps.append(task.face_distances(env.state()["ucav_pos_m"][None, :])[0, face])
        assert not (term or trunc)
    assert gaps[0] > 1.0, gaps
    assert not env.sim.task.on_face[0]
    assert gaps[0] < gaps[1] < gaps[2], gaps


def test_random_reference_share_of_steps_on_a_face():
    """The authors' random agent at level 3 spends ~7.5 % of its steps on a map face in
    their simulator; ours must be of that order (it was ~80 % while the velocity kept
    pointing out of the map)."""
    s = evaluate("random", level=3, target="random", episodes=200, seed=3)
    assert 0.02 < s["face_share"] < 0.15, s["face_share"]
