"""How far the JSBSim fast reset's episodes stray from the full trim's (docs/jsbsim.md).

For ``--starts`` random starts (the F-16's band of heights 2-6.5 km, level or +-11 deg of
flight path, 250 m/s or 150-380 m/s, any heading; each with a random command sequence,
gentle or harsh, as ``tests/test_jsbsim_fast_reset.py`` draws them), one aircraft reset by
JSBSim's full trim and one by the fast path fly the same commands for ``--steps`` agent
steps; prints the largest gap in map position [m], velocity [m/s] and nz [g] over the
first 25 steps (10 s) and over all, each start's and the worst, and whether the fast path
flew each start.

Usage::

    python scripts/fast_reset_gap.py [--starts 16] [--steps 100] [--seed 5]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from fdm_explorer.config import OriginConfig, load_aircraft
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

TAU_S = 0.4


def starts(n: int, steps: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        h = rng.uniform(2000, 6500)
        hd = rng.uniform(-np.pi, np.pi)
        g = rng.choice([0.0, rng.uniform(-0.2, 0.2)])
        v = rng.choice([250.0, rng.uniform(150, 380)])
        pos = np.array([[rng.uniform(-8000, 8000), rng.uniform(-8000, 8000), h]])
        vel = v * np.array([[math.cos(g) * math.cos(hd), math.cos(g) * math.sin(hd), math.sin(g)]])
        cmds = rng.uniform(-30, 30, size=(steps, 1, 3)) * rng.choice([0.1, 1.0])
        yield pos, vel, cmds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=16)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args(argv)
    profile = load_aircraft("f16")
    full = JsbsimDynamics(1, TAU_S, profile, OriginConfig())
    fast = JsbsimDynamics(1, TAU_S, profile, OriginConfig(), fast_reset=True)
    worst = np.zeros((2, 3))
    for pos, vel, cmds in starts(args.starts, args.steps, args.seed):
        n_fast = fast._trim_cache.fast
        full.reset(pos, vel)
        fast.reset(pos, vel)
        path = "fast" if fast._trim_cache.fast > n_fast else "full trim"
        gaps = []
        for k in range(args.steps):
            full.step(cmds[k])
            fast.step(cmds[k])
            gaps.append(
                (
                    np.abs(full.pos_m - fast.pos_m).max(),
                    np.abs(full.vel_mps - fast.vel_mps).max(),
                    abs(full.nz[0] - fast.nz[0]),
                )
            )
            if full.status[0] or fast.status[0]:
                break
        g = np.array(gaps)
        early, all_ = g[:25].max(axis=0), g.max(axis=0)
        worst = np.maximum(worst, [early, all_])
        speed = float(np.linalg.norm(vel))
        gamma = math.degrees(math.asin(vel[0, 2] / speed))
        print(
            f"v {speed:5.1f} m/s gamma {gamma:+5.1f} deg h {pos[0, 2]:6.0f} m ({path}): "
            f"10 s {early[0]:.4f} m {early[1]:.5f} m/s {early[2]:.5f} g; {len(g)} steps "
            f"{all_[0]:.4f} m {all_[1]:.5f} m/s {all_[2]:.5f} g"
        )
    print(
        f"worst over {args.starts} starts: 10 s {worst[0, 0]:.4f} m {worst[0, 1]:.5f} m/s "
        f"{worst[0, 2]:.5f} g; {args.steps} steps {worst[1, 0]:.4f} m {worst[1, 1]:.5f} m/s "
        f"{worst[1, 2]:.5f} g"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
