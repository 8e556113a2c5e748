"""Cost of rendering (``render_mode="rgb_array"``), against the same env stepped without a
render mode in the same run.

Prints, for each registered id asked for (default: the paper's and the twin's; JSBSim's
with ``--ids all``):

- the env's steps/s without a render mode, with ``render_mode="rgb_array"`` (the episode
  recorded for the picture, no frame drawn) and with a frame drawn every step;
- the time of one frame [ms], wall-clock and CPU (medians of the frames drawn; on a
  shared machine the CPU time is the one that does not move with the load), the aim being
  <= 30 ms;
- the step time with a render mode but no frame as a ratio to the step without one (what
  rendering costs when it is not asked for: 1.0 when it costs nothing).

Usage: ``python scripts/benchmarks/bench_render.py [--steps 600] [--ids all]``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym

import fdm_explorer

AIM_MS = 30.0


def fly(env_id: str, steps: int, render_mode: str | None, draw: bool) -> tuple[float, list, list]:
    """Steps/s of ``steps`` random-action steps (resets included) and the frame times [s],
    wall-clock and CPU."""
    env = gym.make(env_id, render_mode=render_mode)
    env.reset(seed=0)
    env.action_space.seed(0)
    frames: list[float] = []
    cpu: list[float] = []
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if draw:
            f0, c0 = time.perf_counter(), time.process_time()
            env.render()
            frames.append(time.perf_counter() - f0)
            cpu.append(time.process_time() - c0)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate, frames, cpu


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=600)
    p.add_argument(
        "--ids",
        choices=("fast", "all"),
        default="fast",
        help="fast: the kinematic ids; all: ExplorerF16-v0 (JSBSim) too",
    )
    args = p.parse_args()
    ids = [fdm_explorer.ENV_ID, fdm_explorer.F16_TWIN_ID]
    if args.ids == "all":
        ids.append(fdm_explorer.F16_ID)
    print(
        f"{platform.python_implementation()} {platform.python_version()}, {args.steps} steps each"
    )
    for env_id in ids:
        fly(env_id, 50, "rgb_array", True)  # warm-up (JIT, fonts)
        off, _, _ = fly(env_id, args.steps, None, False)
        on, _, _ = fly(env_id, args.steps, "rgb_array", False)
        drawn, frames, cpu = fly(env_id, args.steps, "rgb_array", True)
        ms = 1000.0 * statistics.median(frames)
        cpu_ms = 1000.0 * statistics.median(cpu)
        print(
            f"{env_id}: {off:,.0f} steps/s without a render mode, {on:,.0f} with "
            f"rgb_array and no frame (x{off / on:.2f} the time), {drawn:,.0f} drawing "
            f"every step; one frame {ms:.1f} ms median wall-clock ("
            f"{1000.0 * max(frames):.1f} ms max), {cpu_ms:.1f} ms median CPU (aim <= "
            f"{AIM_MS:g} ms: {'met' if ms <= AIM_MS else 'NOT met'} wall-clock, "
            f"{'met' if cpu_ms <= AIM_MS else 'NOT met'} CPU)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
