"""JSBSim over several processes: evaluation and the training vector env, 1 vs N workers.

Prints, in one run:

1. ``run_episodes`` of ``--episodes`` level-3 JSBSim episodes (policy ``pn``, seed 0) with
   ``workers=1`` and ``workers=N``: wall time, episodes/s, agent-steps/s and their ratio
   (the per-episode metrics must be identical: checked);
2. ``SB3VecEnv`` with ``--n-envs`` JSBSim envs stepped by 1 process (in-process
   ``ExplorerVectorEnv``) and by N (``ParallelVectorEnv``): batch steps/s, env steps/s
   and their ratio, under constant actions.

Worker start-up (a fresh interpreter, imports, FDM loading) is included in the
evaluation figures, excluded from the step rates (measured after ``reset``).

Usage::

    python scripts/benchmarks/bench_workers.py [--episodes 64] [--n-envs 32] [--steps 150]
        [--workers N]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from fdm_explorer.evaluation.runner import PolicySource, resolve, run_episodes
from fdm_explorer.learning.vec_env import SB3VecEnv


def bench_evaluate(episodes: int, workers: int) -> tuple[float, list[dict]]:
    sc, prof = resolve("jsbsim", level=3)
    t0 = time.perf_counter()
    eps, _ = run_episodes(
        PolicySource(baseline="pn", seed=0), sc, prof, "jsbsim", episodes, 0, workers=workers
    )
    return time.perf_counter() - t0, eps


def bench_vec_env(n_envs: int, workers: int, steps: int) -> float:
    env = SB3VecEnv.make(n_envs, workers=workers, dynamics="jsbsim", level=3)
    try:
        env.seed(0)
        env.reset()
        actions = np.tile(np.array([[0.0, 0.3, 0.2]], np.float32), (n_envs, 1))
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        return time.perf_counter() - t0
    finally:
        env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=64)
    p.add_argument("--n-envs", type=int, default=32)
    p.add_argument("--steps", type=int, default=150, help="batch steps of the vector env")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    a = p.parse_args()
    n = a.workers
    print(f"cores: {os.cpu_count()}, workers: 1 vs {n}")
    walls = {}
    results = {}
    for w in (1, n):
        wall, eps = bench_evaluate(a.episodes, w)
        steps = sum(e["steps"] for e in eps)
        walls[w], results[w] = wall, eps
        print(
            f"evaluate {a.episodes} JSBSim level-3 episodes (pn), workers={w}: {wall:.1f} s, "
            f"{a.episodes / wall:.2f} episodes/s, {steps / wall:,.0f} agent steps/s"
        )
    same = results[1] == results[n]
    print(
        f"evaluate speed-up workers={n} vs 1: {walls[1] / walls[n]:.2f}x (metrics "
        f"identical: {same})"
    )
    rates = {}
    for w in (1, n):
        wall = bench_vec_env(a.n_envs, w, a.steps)
        rates[w] = a.steps / wall
        print(
            f"SB3VecEnv {a.n_envs} JSBSim envs, workers={w}: {rates[w]:.1f} batch steps/s, "
            f"{rates[w] * a.n_envs:,.0f} env steps/s"
        )
    print(f"SB3VecEnv speed-up workers={n} vs 1: {rates[n] / rates[1]:.2f}x")


if __name__ == "__main__":
    main()
