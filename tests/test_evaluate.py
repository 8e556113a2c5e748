"""Batched evaluation: same per-episode metrics as the single env, seeded initial states."""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import numpy as np
import pytest

from fdm_explorer.config import load_scenario
from fdm_explorer.evaluation import runner as evaluate_module
from fdm_explorer.evaluation.runner import (
    PolicySource,
    WorkerError,
    default_workers,
    evaluate,
    initial_states,
    resolve,
    run_episodes,
    split_ranges,
)
from fdm_explorer.policies.baselines import make_baseline

SUMMARY_KEYS = (
    "capture_rate",
    "tracking_success_rate",
    "hold_ratio",
    "mean_distance_m",
    "mar",
    "bha_mean",
    "episodes",
)


def single_env_metrics(env, policy, starts, i):
    """Fly episode ``i`` of ``starts`` through the Gymnasium env; its final metrics."""
    obs, _ = env.reset(
        seed=0,
        options={
            "ucav_state": (starts["ucav_pos"][i], starts["ucav_vel"][i]),
            "target_state": (starts["target_pos"][i], starts["target_vel"][i]),
        },
    )
    while True:
        obs, _, term, trunc, info = env.step(policy.act(obs))
        if term or trunc:
            return info["episode_metrics"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "policy, target, level", [("pursuit", "straight", 2), ("pn", "evasive", 1)]
)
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


def assert_same_metrics(want: list[dict], got: list[dict]) -> None:
    """Episode by episode the same metrics (floats to 1e-9 relative, the rest equal)."""
    for a, b in zip(want, got, strict=True):
        assert a.keys() == b.keys()
        for key, value in a.items():
            if isinstance(value, float):
                assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
            else:
                assert b[key] == value, key


def test_chunks_do_not_change_results(monkeypatch):
    """Splitting the episodes into several batches changes nothing."""
    sc, prof = resolve("kinematic", level=1, target="straight")
    pol = make_baseline("pursuit", sc, prof)
    whole, _ = run_episodes(pol, sc, prof, "kinematic", 5, 3)
    monkeypatch.setitem(evaluate_module.CHUNK, "kinematic", 2)
    parts, _ = run_episodes(pol, sc, prof, "kinematic", 5, 3)
    assert_same_metrics(whole, parts)


class _Straight:
    """Deterministic and batch-free: every UCAV holds its course (zero command)."""

    def act(self, obs):
        return np.zeros((obs.shape[0], 3), dtype=np.float32)


def test_batched_equals_single_episodes_under_terminate():
    """Under ``terminate`` a finished row is re-reported every later step of its batch
    (the batch runs on until its last episode ends): the first report is the episode's.
    8 episodes flown straight out of the map as one batch give the metrics of each flown
    alone (chunks of 1), though they end at different steps."""
    sc, prof = resolve("kinematic", level=1, target="straight", boundary="terminate")
    batched, _ = run_episodes(_Straight(), sc, prof, "kinematic", 8, 4, chunk=8, workers=1)
    alone, _ = run_episodes(_Straight(), sc, prof, "kinematic", 8, 4, chunk=1, workers=1)
    assert {m["termination"] for m in alone} == {"out_of_bounds"}
    assert len({m["steps"] for m in alone}) >= 4  # the batch outlives most of its episodes
    assert_same_metrics(alone, batched)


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
        assert (
            (p[:, 2] >= m.h_min_m + m.spawn_margin_m) & (p[:, 2] <= m.h_max_m - m.spawn_margin_m)
        ).all()
    # the JSBSim back end's scenario (terminate rule) and aircraft (F-16, another start
    # speed) get the same positions and directions for the same seed
    sc_j, prof_j = resolve("jsbsim", level=3, target="random")
    assert prof_j.start_speed_mps != prof.start_speed_mps
    j = initial_states(sc_j, prof_j, 10, 1)
    for key in ("ucav_pos", "target_pos", "target_vel"):
        np.testing.assert_array_equal(j[key], a[key])
    np.testing.assert_allclose(
        j["ucav_vel"] / prof_j.start_speed_mps, a["ucav_vel"] / prof.start_speed_mps, atol=1e-12
    )


def test_recorded_trajectory_matches_metrics():
    sc, prof = resolve("kinematic", level=1, target="straight")
    eps, trajs = run_episodes(
        make_baseline("pursuit", sc, prof), sc, prof, "kinematic", 3, 0, record=2
    )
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


# ------------------------------------------------------------------ worker processes

SHORT = load_scenario("explorer").replace(episode={"duration_s": 8.0})


class FailingSource(PolicySource):
    """A baseline that fails in the chunk starting at episode ``fail_at`` (in a worker)."""

    fail_at: int = 4
    how: str = "raise"

    def build(self, scenario, profile, lo, hi):
        if lo == self.fail_at:
            if self.how == "exit":
                os._exit(3)
            raise RuntimeError("FGFDMExec: boom at chunk")
        return super().build(scenario, profile, lo, hi)


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["kinematic", "jsbsim"])
def test_workers_fly_exactly_the_same_episodes(dynamics):
    """workers=1 and workers=2 give identical per-episode metrics and trajectories (a
    random policy: each chunk seeds its own) in episode order."""
    sc, prof = resolve(dynamics, scenario=SHORT, level=3)
    src = PolicySource(baseline="random", seed=11)
    one, tr1 = run_episodes(src, sc, prof, dynamics, 10, 11, chunk=4, record=6, workers=1)
    two, tr2 = run_episodes(src, sc, prof, dynamics, 10, 11, chunk=4, record=6, workers=2)
    assert len(one) == 10 and one == two
    assert len({m["episode_return"] for m in one}) > 1
    assert len(tr1) == len(tr2) == 6
    for a, b in zip(tr1, tr2, strict=True):
        for key, value in a.arrays().items():
            np.testing.assert_array_equal(value, b.arrays()[key])
        assert a.metrics == b.metrics
    # the episodes of a chunk are those of that chunk flown alone
    sc4 = run_episodes(src, sc, prof, dynamics, 10, 11, chunk=4, workers=3)[0]
    assert sc4 == one


def test_split_ranges_are_chunk_aligned_and_cover_all():
    assert split_ranges(64, 8, 2) == [(0, 32), (32, 64)]
    assert split_ranges(10, 4, 2) == [(0, 8), (8, 10)]
    assert split_ranges(10, 4, 8) == [(0, 4), (4, 8), (8, 10)]
    assert split_ranges(3, 8, 4) == [(0, 3)]


def test_default_workers():
    cores = os.cpu_count() or 1
    assert default_workers("kinematic", 10_000) == 1
    assert default_workers("jsbsim", 100) == min(cores, 13)
    assert default_workers("jsbsim", 8) == 1


@pytest.mark.slow
def test_evaluate_with_workers_keeps_its_summary():
    base = {"dynamics": "jsbsim", "scenario": SHORT, "level": 3, "episodes": 12, "seed": 2}
    one = evaluate("pn", **base, workers=1)
    two = evaluate("pn", **base, workers=2)
    assert one.pop("workers") == 1 and two.pop("workers") == 2
    assert one == two and "nz_max_abs" in one and "terminations" in one


def test_bad_workers_and_policy_objects_are_one_line():
    sc, prof = resolve("kinematic", level=1)
    for bad in (0, -1, 1.5, True, 10**6):
        with pytest.raises(ValueError, match=r"workers = .* must be an integer in \[1, 256\]"):
            run_episodes(PolicySource(baseline="pn"), sc, prof, "kinematic", 4, 0, workers=bad)
    pol = make_baseline("pn", sc, prof)
    with pytest.raises(ValueError, match="needs a PolicySource"):
        run_episodes(pol, sc, prof, "kinematic", 4, 0, chunk=2, workers=2)
    with pytest.raises(ValueError, match="policy object flies in this process"):
        evaluate("pn", policy=pol, workers=2)
    with pytest.raises(ValueError, match="greedy"):  # checked before any worker starts
        run_episodes(
            PolicySource(baseline="greedy"), sc, prof, "kinematic", 4, 0, chunk=2, workers=2
        )
    with pytest.raises(ValueError, match="exactly one of"):
        PolicySource()


@pytest.mark.parametrize(
    "how, words",
    [
        ("raise", ["failed", "RuntimeError", "FGFDMExec: boom at chunk"]),
        ("exit", ["died", "exit code 3"]),
    ],
)
def test_a_failing_worker_ends_the_run_in_one_line(how, words):
    sc, prof = resolve("kinematic", level=1)
    src = FailingSource(baseline="pn")
    object.__setattr__(src, "how", how)
    t0 = time.perf_counter()
    with pytest.raises(WorkerError) as err:
        run_episodes(src, sc, prof, "kinematic", 40, 0, chunk=4, workers=2)
    text = str(err.value)
    assert "evaluation worker 1 of 2 (episodes 0-19)" in text and "\n" not in text
    assert all(w in text for w in words), text
    assert time.perf_counter() - t0 < 30
    assert not [p for p in mp.active_children() if p.name.startswith("fdm-explorer")]


def _in_daemon(q):
    sc, prof = resolve("jsbsim", scenario=SHORT, level=3)
    q.put(default_workers("jsbsim", 100))
    try:
        run_episodes(PolicySource(baseline="pn"), sc, prof, "jsbsim", 16, 0, workers=2)
    except ValueError as exc:
        q.put(str(exc))


def test_a_daemonic_process_flies_in_process():
    """Inside a Pool-style daemonic process (reproduce --jobs) the default is 1 worker and
    more are a one-line error, not multiprocessing's assertion."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_in_daemon, args=(q,), daemon=True)
    p.start()
    got = [q.get(timeout=60), q.get(timeout=60)]
    p.join(10)
    assert got[0] == 1 and "daemonic" in got[1]
