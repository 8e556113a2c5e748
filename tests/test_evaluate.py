"""Batched evaluation: same per-episode metrics as the single env, seeded initial states."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer import evaluate as evaluate_module
from fdm_explorer.evaluate import evaluate, initial_states, resolve, run_episodes
from fdm_explorer.policies import make_baseline

SUMMARY_KEYS = ("capture_rate", "tracking_success_rate", "hold_ratio", "mean_distance_m", "mar",
                "bha_mean", "episodes")


def single_env_metrics(env, policy, starts, i):
    """Fly episode ``i`` of ``starts`` through the Gymnasium env; its final metrics."""
    obs, _ = env.reset(seed=0, options={
        "ucav_state": (starts["ucav_pos"][i], starts["ucav_vel"][i]),
        "target_state": (starts["target_pos"][i], starts["target_vel"][i])})
    while True:
        obs, _, term, trunc, info = env.step(policy.act(obs))
        if term or trunc:
            return info["episode_metrics"]


@pytest.mark.slow
@pytest.mark.parametrize("policy, target, level", [("pursuit", "straight", 2),
                                                  ("pn", "evasive", 1)])
def test_batched_equals_single_env(policy, target, level, make_env):
    """N episodes stepped as one batch give the per-episode metrics of the single env
    flown from the same initial states (deterministic policy, non-random target)."""
    n, seed = 6, 5
    sc, prof = resolve("kinematic", level=level, target=target)
    pol = make_baseline(policy, sc, prof)
    batched, _ = run_episodes(pol, sc, prof, "kinematic", n, seed)
    assert len(batched) == n
    starts = initial_states(sc, prof, n, seed)
    env = make_env(dynamics="kinematic", level=level, target=target)
    for i in range(n):
        single = single_env_metrics(env, pol, starts, i)
        assert single.keys() == batched[i].keys()
        for key, value in single.items():
            if isinstance(value, float):
                assert batched[i][key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
            else:
                assert batched[i][key] == value, key


def test_chunks_do_not_change_results(monkeypatch):
    """Splitting the episodes into several batches changes nothing."""
    sc, prof = resolve("kinematic", level=1, target="straight")
    pol = make_baseline("pursuit", sc, prof)
    whole, _ = run_episodes(pol, sc, prof, "kinematic", 5, 3)
    monkeypatch.setitem(evaluate_module.CHUNK, "kinematic", 2)
    parts, _ = run_episodes(pol, sc, prof, "kinematic", 5, 3)
    for a, b in zip(whole, parts, strict=True):
        assert a.keys() == b.keys()
        for key, value in a.items():
            if isinstance(value, float):
                assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
            else:
                assert b[key] == value, key


def test_initial_states_seeded_and_back_end_free():
    """Initial states depend on the seed only (same for every back end's scenario)."""
    sc, prof = resolve("kinematic", level=3, target="random")
    a = initial_states(sc, prof, 10, 1)
    b = initial_states(sc, prof, 10, 1)
    c = initial_states(sc, prof, 10, 2)
    for key in a:
        assert a[key].shape == (10, 3)
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["ucav_pos"], c["ucav_pos"])
    np.testing.assert_allclose(np.linalg.norm(a["ucav_vel"], axis=1), prof.start_speed_mps)
    np.testing.assert_allclose(np.linalg.norm(a["target_vel"], axis=1), sc.target.speed_mps)
    m = sc.map
    for key in ("ucav_pos", "target_pos"):  # inside the map, off the faces by the margin
        p = a[key]
        assert (np.abs(p[:, :2]) <= m.half_width_m - m.spawn_margin_m).all()
        assert ((p[:, 2] >= m.h_min_m + m.spawn_margin_m)
                & (p[:, 2] <= m.h_max_m - m.spawn_margin_m)).all()
    # the JSBSim back end's scenario (terminate rule) and aircraft (F-16, another start
    # speed) get the same positions and directions for the same seed
    sc_j, prof_j = resolve("jsbsim", level=3, target="random")
    assert prof_j.start_speed_mps != prof.start_speed_mps
    j = initial_states(sc_j, prof_j, 10, 1)
    for key in ("ucav_pos", "target_pos", "target_vel"):
        np.testing.assert_array_equal(j[key], a[key])
    np.testing.assert_allclose(j["ucav_vel"] / prof_j.start_speed_mps,
                               a["ucav_vel"] / prof.start_speed_mps, atol=1e-12)


def test_recorded_trajectory_matches_metrics():
    sc, prof = resolve("kinematic", level=1, target="straight")
    eps, trajs = run_episodes(make_baseline("pursuit", sc, prof), sc, prof, "kinematic", 3, 0,
                              record=2)
    assert len(trajs) == 2
    for tr, m in zip(trajs, eps, strict=False):
        arr = tr.arrays()
        assert arr["ucav_pos_m"].shape == (m["steps"], 3)
        assert arr["distance_m"][-1] == pytest.approx(m["final_distance_m"])
        assert np.mean(arr["distance_m"]) == pytest.approx(m["mean_distance_m"])
        assert tr.metrics == m


def test_evaluate_summary():
    """``evaluate`` returns the summary keys plus what was run; the same seed repeats it."""
    s = evaluate("pursuit", level=1, target="straight", episodes=8, seed=4)
    assert all(k in s for k in SUMMARY_KEYS)
    assert s["episodes"] == 8 and s["policy"] == "pursuit" and s["tau_s"] == 1.0
    assert s["target"] == "straight" and s["dynamics"] == "kinematic"
    assert 0.0 <= s["capture_rate"] <= 1.0 and 0.0 <= s["bha_mean"] <= 1.0
    assert evaluate("pursuit", level=1, target="straight", episodes=8, seed=4) == s
    assert evaluate("pursuit", level=1, target="straight", episodes=8, seed=5) != s
