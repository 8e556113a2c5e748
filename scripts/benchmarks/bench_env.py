"""Speed of the kinematic environment, against a bare numpy CA loop measured in the same run.

Prints, in one run:

- single-env steps/s of ``gymnasium.make("fdm_explorer/Explorer-v0")`` (wrappers included)
  and of the unwrapped env, random target, constant action, resets included;
- batched env-steps/s of the vectorised core (``TrackingSim``) at N = 1024 (and others),
  and of the native vector env ``gymnasium.make_vec`` over it (autoreset included);
- the same for a bare numpy loop that only does the CA update ``p += tau v + tau^2/2 a;
  v += tau a`` on arrays of the same shape, and each env figure as a ratio to it.

Usage: ``python scripts/benchmarks/bench_env.py [--seconds 3] [--sizes 1024]``. Aims (issue 2):
single env >= 20 000 steps/s, batched >= 2 000 000 env-steps/s at N = 1024.
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import numpy as np

import fdm_explorer  # noqa: F401  (registers the env)
from fdm_explorer.config import load_aircraft, load_scenario
from fdm_explorer.sim.engine import TrackingSim


def _rate(fn, seconds: float, per_call: int) -> float:
    """Calls ``fn`` until ``seconds`` have passed (after a short warm-up); items/s."""
    for _ in range(200):
        fn()
    n = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(100):
            fn()
        n += 100
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n * per_call / dt


def bench_single(seconds: float, unwrapped: bool) -> float:
    env = gym.make("fdm_explorer/Explorer-v0", dynamics="kinematic", level=3, target="random")
    e = env.unwrapped if unwrapped else env
    e.reset(seed=0)
    action = np.array([0.3, 0.5, -0.2], dtype=np.float32)

    def one() -> None:
        _, _, term, trunc, _ = e.step(action)
        if term or trunc:
            e.reset()

    return _rate(one, seconds, 1)


def bench_batched(n: int, seconds: float) -> float:
    sim = TrackingSim(load_scenario(), load_aircraft("paper-ucav"), "kinematic", n)
    sim.reset(np.random.default_rng(0))
    action = np.tile(np.array([0.3, 0.5, -0.2]), (n, 1))

    def one() -> None:
        res = sim.step(action)
        if res.episode_metrics:
            sim.reset(mask=res.terminated | res.truncated)

    return _rate(one, seconds, n)


def bench_vector(n: int, seconds: float) -> float:
    envs = gym.make_vec("fdm_explorer/Explorer-v0", num_envs=n, level=3, target="random")
    envs.reset(seed=0)
    action = np.tile(np.array([0.3, 0.5, -0.2], dtype=np.float32), (n, 1))
    return _rate(lambda: envs.step(action), seconds, n)


def bench_bare(n: int, seconds: float, tau: float = 0.4) -> float:
    p = np.zeros((n, 3))
    v = np.full((n, 3), 100.0)
    a = np.full((n, 3), 0.1)
    half_tau2 = 0.5 * tau * tau

    def one() -> None:
        p.__iadd__(tau * v + half_tau2 * a)
        v.__iadd__(tau * a)

    return _rate(one, seconds, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="timing window per figure")
    ap.add_argument("--sizes", type=int, nargs="*", default=[1024], help="batch sizes N")
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"jit {fdm_explorer.core.jit.JIT_ENABLED}, {platform.machine()}"
    )
    bare1 = bench_bare(1, args.seconds)
    single = bench_single(args.seconds, unwrapped=False)
    single_u = bench_single(args.seconds, unwrapped=True)
    print(f"bare numpy CA loop, N=1:            {bare1:12,.0f} steps/s")
    print(
        f"single env (gym.make):              {single:12,.0f} steps/s  "
        f"ratio to bare {single / bare1:.3f}  (aim >= 20,000)"
    )
    print(
        f"single env (unwrapped):             {single_u:12,.0f} steps/s  "
        f"ratio to bare {single_u / bare1:.3f}"
    )
    for n in args.sizes:
        bare = bench_bare(n, args.seconds)
        batched = bench_batched(n, args.seconds)
        print(f"bare numpy CA loop, N={n:<5d}        {bare:12,.0f} env-steps/s")
        vector = bench_vector(n, args.seconds)
        print(
            f"batched env core, N={n:<5d}          {batched:12,.0f} env-steps/s  "
            f"ratio to bare {batched / bare:.3f}  (aim >= 2,000,000 at N=1024)"
        )
        print(
            f"gym.make_vec vector env, N={n:<5d}   {vector:12,.0f} env-steps/s  "
            f"ratio to bare {vector / bare:.3f}"
        )


if __name__ == "__main__":
    main()
