"""ParallelVectorEnv: the native vector env split over worker processes, equal to its
workers' in-process envs; SB3VecEnv on it; its workers stop on close and on failure."""

from __future__ import annotations

import numpy as np
import pytest

from fdm_explorer.config import load_scenario
from fdm_explorer.envs.parallel import ParallelVectorEnv, WorkerError, split_envs, worker_seed
from fdm_explorer.envs.vector import ExplorerVectorEnv

SHORT = load_scenario("explorer").replace(episode={"duration_s": 3.0})


@pytest.fixture
def envs():
    made: list = []
    yield made
    for e in made:
        e.close()


def references(n: int, workers: int, **kwargs) -> list[ExplorerVectorEnv]:
    return [ExplorerVectorEnv(num_envs=hi - lo, **kwargs) for lo, hi in split_envs(n, workers)]


@pytest.mark.parametrize("dynamics", ["kinematic", "jsbsim"])
def test_equals_its_workers_in_process_envs(dynamics, envs):
    """Each worker flies what an in-process ExplorerVectorEnv of its share, seeded with
    seed + its first sub-environment, flies: observations, rewards, ends, metrics, final
    observations (Gymnasium's rule: sub-environment j is seeded seed + j)."""
    n, w = 5, 2
    kw = {"dynamics": dynamics, "scenario": SHORT, "level": 3}
    par = ParallelVectorEnv(n, workers=w, **kw)
    refs = references(n, w, **kw)
    envs += [par, *refs]
    obs, info = par.reset(seed=7)
    ref = [r.reset(seed=7 + lo) for r, (lo, _) in zip(refs, split_envs(n, w), strict=True)]
    np.testing.assert_array_equal(obs, np.concatenate([o for o, _ in ref]))
    np.testing.assert_array_equal(
        info["distance_m"], np.concatenate([i["distance_m"] for _, i in ref])
    )
    assert not np.array_equal(obs[0], obs[3])  # each worker draws its own stream
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(45):  # 3 s episodes at tau 0.1 s: every env ends once
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        po, pr, pt, ptr, pi = par.step(a)
        outs = [r.step(a[lo:hi]) for r, (lo, hi) in zip(refs, split_envs(n, w), strict=True)]
        for got, i in zip((po, pr, pt, ptr), range(4), strict=True):
            np.testing.assert_array_equal(got, np.concatenate([o[i] for o in outs]))
        for key in ("distance_m", "nz", "ny"):
            np.testing.assert_array_equal(pi[key], np.concatenate([o[4][key] for o in outs]))
        if pt.any() or ptr.any():
            done = pt | ptr
            np.testing.assert_array_equal(pi["_episode_metrics"], done)
            np.testing.assert_array_equal(pi["_final_obs"], done)
            merged = [
                m
                for (lo, hi), o in zip(split_envs(n, w), outs, strict=True)
                for m in (
                    o[4]["episode_metrics"] if "episode_metrics" in o[4] else [None] * (hi - lo)
                )
            ]
            assert list(pi["episode_metrics"]) == merged
            for i in np.flatnonzero(done):
                assert pi["final_obs"][i].shape == (12,)
            ended += int(done.sum())
        else:
            assert "episode_metrics" not in pi and "final_obs" not in pi
    assert ended >= n


def test_reset_mask_and_states_reach_the_right_workers(envs):
    n = 4
    par = ParallelVectorEnv(n, workers=2, scenario=SHORT)
    envs.append(par)
    obs0, _ = par.reset(seed=1)
    pos = np.array([[100.0, 200.0, 3000.0], [-100.0, 50.0, 4000.0]])
    vel = np.array([[150.0, 0.0, 0.0], [0.0, 150.0, 0.0]])
    mask = np.array([False, True, False, True])  # one env of each worker
    obs, info = par.reset(options={"reset_mask": mask, "ucav_state": (pos, vel)})
    np.testing.assert_array_equal(obs[~mask], obs0[~mask])
    assert not np.array_equal(obs[mask], obs0[mask])
    refs = references(n, 2, scenario=SHORT)
    envs += refs
    want = []
    for k, r in enumerate(refs):
        r.reset(seed=worker_seed(1, 2 * k, 2 * k + 2))
        o, _ = r.reset(
            options={
                "reset_mask": mask[2 * k : 2 * k + 2],
                "ucav_state": (pos[k : k + 1], vel[k : k + 1]),
            }
        )
        want.append(o)
    np.testing.assert_array_equal(obs, np.concatenate(want))
    obs2, _ = par.reset(options={"reset_mask": np.array([True, False, False, False])})
    np.testing.assert_array_equal(obs2[1:], obs[1:])  # worker 2 kept flying


@pytest.mark.parametrize(
    "workers, needle", [(0, "[1, 3]"), (4, "[1, 3]"), (1.5, "1.5"), (True, "True")]
)
def test_bad_workers_are_one_line(workers, needle):
    with pytest.raises(ValueError, match="workers") as err:
        ParallelVectorEnv(3, workers=workers)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_bad_options_fail_in_the_parent_first():
    with pytest.raises(ValueError, match="concorde"):
        ParallelVectorEnv(2, workers=2, aircraft="concorde")


def test_close_joins_the_workers_and_a_dead_worker_is_one_line(envs):
    par = ParallelVectorEnv(2, workers=2, scenario=SHORT)
    par.reset(seed=0)
    procs = list(par._procs)
    assert all(p.is_alive() for p in procs)
    par.close()
    assert not any(p.is_alive() for p in procs)
    with pytest.raises(RuntimeError, match="closed"):
        par.step(np.zeros((2, 3), np.float32))
    par = ParallelVectorEnv(2, workers=2, scenario=SHORT)
    envs.append(par)
    par.reset(seed=0)
    par._procs[1].kill()
    par._procs[1].join()
    with pytest.raises(WorkerError, match=r"env worker 2 of 2 \(sub-environments 1-1\) died"):
        par.step(np.zeros((2, 3), np.float32))
    assert par.closed and not par._procs[0].is_alive()


def test_a_bad_action_is_the_envs_value_error(envs):
    par = ParallelVectorEnv(2, workers=2, scenario=SHORT)
    envs.append(par)
    par.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        par.step(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]], np.float32))


def test_sb3_vec_env_steps_it_and_restores_its_rng_states(envs):
    pytest.importorskip("stable_baselines3")
    from fdm_explorer.learning.vec_env import SB3VecEnv

    env = SB3VecEnv.make(4, workers=2, scenario=SHORT)
    envs.append(env)
    assert env.num_envs == 4 and env.observation_space.shape == (12,)
    env.seed(3)
    env.reset()
    state = env.rng_state()
    assert isinstance(state, list) and len(state) == 4  # one per sub-environment
    a = np.zeros((4, 3), np.float32)
    for _ in range(35):  # through the autoresets at 3 s: they draw
        obs, _, done, infos = env.step(a)
        assert all("terminal_observation" in infos[i] for i in np.flatnonzero(done))
    assert env.rng_state() != state
    env.set_rng_state(state)
    assert env.rng_state() == state
    with pytest.raises(ValueError, match="4 sub-environments"):
        env.env.set_rng_state(state + state)


@pytest.mark.parametrize("thread", [False, True])
def test_a_ctrl_c_while_workers_start_is_held_not_lost(thread):
    """A SIGINT that lands while workers start (``sigint_held``) is neither lost nor
    raised inside the block (where it would leave a started worker unrecorded): it is
    raised once the block is done, also when another thread of the process takes the
    signal. A process started meanwhile starts with SIGINT blocked or ignored."""
    import os
    import signal
    import subprocess
    import threading

    from fdm_explorer.envs.parallel import sigint_held

    stop = threading.Event()
    if thread:  # a thread with SIGINT unblocked: the kernel may hand the signal to it
        threading.Thread(target=stop.wait, daemon=True).start()
    old = signal.signal(signal.SIGINT, signal.default_int_handler)  # (a suite run in the
    reached = False  # background ignores it)
    try:
        with pytest.raises(KeyboardInterrupt):
            with sigint_held():
                child = subprocess.run(
                    ["grep", "-E", "^Sig(Blk|Ign)", "/proc/self/status"],
                    capture_output=True,
                    text=True,
                ).stdout
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(100):  # bytecodes enough for a handler to run
                    pass
                reached = True
    finally:
        signal.signal(signal.SIGINT, old)
        stop.set()
    assert reached
    masks = dict(line.split(":") for line in child.split("\n") if line)
    assert any(int(masks[k], 16) & (1 << (signal.SIGINT - 1)) for k in ("SigBlk", "SigIgn"))
