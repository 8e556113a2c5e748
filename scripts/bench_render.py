"""Cost of rendering (``render_mode="rgb_array"``), against the same env stepped without a
render mode in the same run.

Prints, for each registered id asked for (default: the paper's and the twin's; JSBSim's
with ``--ids all``):

- the env's steps/s without a render mode, with ``render_mode="rgb_array"`` (the episode
  recorded for the picture, no frame drawn) and with a frame drawn every step;
- the time of one frame [ms] (median of the frames drawn), the aim being <= 30 ms;
- the step time with a render mode but no frame as a ratio to the step without one (what
  rendering costs when it is not asked for: 1.0 when it costs nothing).

Usage: ``python scripts/bench_render.py [--steps 600] [--ids all]``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym

import fdm_explorer

AIM_MS = 30.0


def fly(env_id: str, steps: int, render_mode: str | None, draw: bool) -> tuple[float, list]:
    """Steps/s of ``steps`` random-action steps (resets included) and the frame times [s]."""
    env = gym.make(env_id, render_mode=render_mode)
    env.reset(seed=0)
    env.action_space.seed(0)
    frames: list[float] = []
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if draw:
            f0 = time.perf_counter()
            env.render()
            frames.append(time.perf_counter() - f0)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate, frames


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--ids", choices=("fast", "all"), default="fast",
                   help="fast: the kinematic ids; all: ExplorerF16-v0 (JSBSim) too")
    args = p.parse_args()
    ids = [fdm_explorer.ENV_ID, fdm_explorer.F16_TWIN_ID]
    if args.ids == "all":
        ids.append(fdm_explorer.F16_ID)
    print(f"{platform.python_implementation()} {platform.python_version()}, "
          f"{args.steps} steps each")
    for env_id in ids:
        fly(env_id, 50, "rgb_array", True)  # warm-up (JIT, fonts)
        off, _ = fly(env_id, args.steps, None, False)
        on, _ = fly(env_id, args.steps, "rgb_array", False)
        drawn, frames = fly(env_id, args.steps, "rgb_array", True)
        ms = 1000.0 * statistics.median(frames)
        print(f"{env_id}: {off:,.0f} steps/s without a render mode, {on:,.0f} with "
              f"rgb_array and no frame (x{off / on:.2f} the time), {drawn:,.0f} drawing "
              f"every step; one frame {ms:.1f} ms median, "
              f"{1000.0 * max(frames):.1f} ms max (aim <= {AIM_MS:g} ms: "
              f"{'met' if ms <= AIM_MS else 'NOT met'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
