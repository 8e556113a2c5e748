"""The CPU cost of one SAC gradient step by network width and minibatch size.

A gradient step of the project's SAC (``make_model`` on the kinematic level-3 task, one
torch thread) with each ``--net-arch`` and ``--batch-sizes``, SB3's update and the lean
one: the fastest of ``--repeats`` runs of ``--steps`` gradient steps each, CPU ms per
step. Where the time falls as the batch shrinks it is arithmetic; what is left at a small
batch is the fixed cost of a step's ~1 200 torch ops.

Usage: ``python scripts/benchmarks/bench_grad_step.py [--net-arch 128,128 64,64]
[--batch-sizes 256 128 32] [--steps 100] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import time

import torch
from stable_baselines3.common.logger import configure

from fdm_explorer.learning import train as training


def per_step_ms(model: object, steps: int, batch: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        model.train(steps, batch)  # type: ignore[attr-defined]
        best = min(best, (time.process_time() - c0) / steps * 1e3)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--net-arch", nargs="+", default=["128,128", "64,64"])
    ap.add_argument("--batch-sizes", nargs="+", type=int, default=[256, 128, 32])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"# SAC gradient step, CPU ms (best of {args.repeats} x {args.steps}), 1 torch thread")
    for arch in args.net_arch:
        widths = [int(w) for w in arch.split(",")]
        for batch in args.batch_sizes:
            line = f"net {arch:>8s}  batch {batch:4d}:"
            for update in ("sb3", "lean"):
                cfg = training.config_from(
                    level=3, seed=0, net_arch=widths, batch_size=batch, sac_update=update
                )
                env = training.make_env(cfg)
                model = training.make_model(cfg, env)
                model.set_logger(configure(None, []))
                model.learn(total_timesteps=2 * cfg.batch_size + cfg.n_envs)
                line += f"  {update} {per_step_ms(model, args.steps, batch, args.repeats):6.2f}"
                env.close()
            print(line, flush=True)


if __name__ == "__main__":
    main()
