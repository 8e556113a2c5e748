"""A full 400 s JSBSim episode flown by the ``pursuit`` baseline (level 3).

The scenario widens the map to +-150 km and flies the target straight, so that the map
boundary is out of the picture: the episode must run to its time limit, and the test is
about the autopilot's protections (load factor, speed floor and ceiling), not the map.
Pure pursuit at full thrust with saturated lateral + normal commands is the case that
used to bleed the F-16's speed to 42-70 m/s (and ran its fuel out after ~270 s).
"""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("jsbsim")

import fdm_explorer  # noqa: E402, F401  (registers the env)
from fdm_explorer.config import load_scenario  # noqa: E402
from fdm_explorer.policies.baselines import make_baseline  # noqa: E402

# Same bound as tests/test_jsbsim_backend.py: the autopilot holds |Nz| <= n_f + 0.1 g on
# every FDM step (autopilot.py's module docstring).
NZ_TOL_G = 0.1
# Speed floor: the protections (nz ceiling and climb limit ramping in above v_min, full
# afterburner below v_min + speed_ref_margin_mps) act on the speed predicted 3 s ahead and
# so keep it above v_min in these episodes (measured minimum ~250 m/s here, 140 m/s in
# saturated pull-ups); 10 m/s allows for a transient dip below v_min.
V_MIN_TOL_MPS = 10.0
# Speed ceiling: the speed reference stops at v_max - speed_ref_margin_mps (measured
# maximum ~383 m/s against v_max = 400 m/s); 10 m/s allows for a dive overshooting it.
V_MAX_TOL_MPS = 10.0
SEED = 0
EPISODE_STEPS = 1000  # 400 s at tau = 0.4 s


def test_pursuit_episode_runs_to_time_limit_within_limits():
    scenario = load_scenario().replace(map={"half_width_m": 150000.0}, target={"model": "straight"})
    env = gym.make("fdm_explorer/Explorer-v0", dynamics="jsbsim", level=3, scenario=scenario)
    try:
        sim = env.unwrapped.sim
        profile = env.unwrapped.profile
        policy = make_baseline("pursuit", env.unwrapped.scenario, profile)
        obs, _ = env.reset(seed=SEED)
        nz, speed = [], []
        done = False
        info: dict = {}
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            done = terminated or truncated
            assert np.all(np.isfinite(obs)), f"non-finite observation at step {len(nz)}"
            nz.append(abs(float(info["nz"])))
            speed.append(float(np.linalg.norm(sim.ucav.vel_mps[0])))
    finally:
        env.close()
    metrics = info["episode_metrics"]
    assert metrics["termination"] == "time_limit", metrics
    assert metrics["steps"] == EPISODE_STEPS
    nz_arr, speed_arr = np.array(nz), np.array(speed)
    assert nz_arr.max() <= profile.n_f + NZ_TOL_G, nz_arr.max()
    assert speed_arr.min() >= profile.v_min_mps - V_MIN_TOL_MPS, speed_arr.min()
    assert speed_arr.max() <= profile.v_max_mps + V_MAX_TOL_MPS, speed_arr.max()
    assert nz_arr.max() > 0.6 * profile.n_f  # it did pull hard


# Episodes 104-111 of the 200-episode `compare-dynamics` evaluation (seed 0, level 3,
# random target, pursuit; episode i is row i % 8 of chunk i // 8): in episode 108 (row 4)
# guidance rolls the lift around in a near-vertical dive at 380 m/s, then pulls out toward
# the map's 500 m floor with a saturated upward command. Before the fix the Euler-bank
# singularity made the bank loop roll at 7 g, which excited an elevator limit cycle that
# the nz loop's proportional gain at ~80 kPa kept going: 12.75 g here (12.84 g worst of the
# 200 episodes). Now 7.35 g (7.4 g worst of the chunk).
CHUNK_LO, CHUNK_N, CHUNK_STEPS, EVAL_EPISODES = 104, 8, 160, 200


def test_guidance_dive_pull_out_chunk_within_load_limits():
    from legacy_starts import legacy_initial_states

    from fdm_explorer.dynamics.base import Status
    from fdm_explorer.evaluation.runner import resolve
    from fdm_explorer.sim.engine import TrackingSim

    scenario, profile = resolve("jsbsim", 3, "random", None, "f16", "explorer", "terminate")
    starts = legacy_initial_states(scenario, profile, EVAL_EPISODES, SEED)  # (that run's)
    rows = slice(CHUNK_LO, CHUNK_LO + CHUNK_N)
    sim = TrackingSim(scenario, profile, "jsbsim", CHUNK_N)
    obs = sim.reset(
        np.random.default_rng([SEED, CHUNK_LO]),
        ucav_state=(starts["ucav_pos"][rows], starts["ucav_vel"][rows]),
        target_state=(starts["target_pos"][rows], starts["target_vel"][rows]),
    )
    policy = make_baseline("pursuit", scenario, profile, SEED)
    peak = np.zeros(CHUNK_N)
    crashed = np.zeros(CHUNK_N, dtype=bool)
    for _ in range(CHUNK_STEPS):
        res = sim.step(policy.act(obs))
        flying = sim.ucav.status != Status.CRASHED  # (a contact step has contact forces)
        crashed |= ~flying
        peak = np.where(flying, np.maximum(peak, np.abs(sim.ucav.nz)), peak)
        obs = res.obs
    assert not crashed.any()
    assert peak.max() <= profile.n_f + NZ_TOL_G, peak.round(2)
    assert peak[4] > 0.8 * profile.n_f  # episode 108 did pull hard
