"""Where a training step's time goes: cProfile of the kinematic training (TrainConfig's
defaults, level 3) for ``--steps`` env steps past the warm-up, SB3's update or the lean one.

Usage: ``python scripts/benchmarks/profile_train.py [--sac-update sb3|lean] [--steps 20000]
[--top 45]``.
Prints the profile's wall time, then the ``--top`` functions by cumulative time and by own
time. Under cProfile every Python call costs more: read the shares, not the totals.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import torch
from stable_baselines3.common.logger import configure

from fdm_explorer.learning import train as training


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sac-update", choices=["sb3", "lean"], default="sb3")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--top", type=int, default=45)
    args = ap.parse_args()
    cfg = training.config_from(level=3, seed=0, learning_starts=1000, sac_update=args.sac_update)
    torch.set_num_threads(cfg.torch_threads)
    env = training.make_env(cfg)
    model = training.make_model(cfg, env)
    model.set_logger(configure(None, []))
    model.learn(total_timesteps=4000)  # past the warm-up: every batch step updates
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    model.learn(total_timesteps=args.steps, reset_num_timesteps=False)
    prof.disable()
    wall = time.perf_counter() - t0
    n_batch = args.steps // cfg.n_envs
    print(
        f"# sac_update {args.sac_update}: {wall:.1f} s (profiled) for {args.steps} env steps, "
        f"{n_batch} batch steps, {n_batch * cfg.gradient_steps} gradient steps"
    )
    for order in ("cumulative", "tottime"):
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats(order).print_stats(args.top)
        print(out.getvalue())
    env.close()


if __name__ == "__main__":
    main()
