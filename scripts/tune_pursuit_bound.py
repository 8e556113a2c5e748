"""Tune ``pursuit-bound``'s gains on selection seeds, never on the test episodes.

Flies a small grid of the law's gains (blend start clearance, cruise speed) on
``--episodes`` episodes of ``explorer-f16`` drawn from ``--seed`` (default 1 000 000, a
seed no report tests on: the reports test on seed 0) with ``--dynamics`` (default
``jsbsim``) and prints one line per setting, best first by (tracking success, in bounds,
hold ratio). The law's class defaults are the chosen setting; the line that made them is
quoted in ``docs/f16-task.md``.

Usage: ``python scripts/tune_pursuit_bound.py [--dynamics jsbsim] [--episodes 32]
[--seed 1000000] [--workers 1]``
"""

from __future__ import annotations

import argparse
import itertools
import time

from fdm_explorer.evaluation.runner import resolve, run_episodes
from fdm_explorer.policies.baselines import PursuitBoundPolicy
from fdm_explorer.sim.metrics import summarize

GRID = {"blend_start_m": (1400.0, 1800.0, 2400.0), "cruise_speed_mps": (310.0, 330.0, 360.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dynamics", default="jsbsim", choices=("kinematic", "jsbsim"))
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=1_000_000)
    args = ap.parse_args()
    if args.seed == 0:
        raise SystemExit("--seed 0 is the reports' test seed: tune on another")
    sc, prof = resolve(args.dynamics, level=3, scenario="explorer-f16")
    rows = []
    print(
        f"# pursuit-bound on {args.episodes} {args.dynamics} episodes of explorer-f16, seed "
        f"{args.seed} (python scripts/tune_pursuit_bound.py --dynamics {args.dynamics} "
        f"--episodes {args.episodes} --seed {args.seed})",
        flush=True,
    )
    for values in itertools.product(*GRID.values()):
        gains = dict(zip(GRID, values, strict=True))
        policy = PursuitBoundPolicy(sc, prof, seed=args.seed)
        for k, v in gains.items():
            setattr(policy, k, v)
        t0 = time.perf_counter()
        eps, _ = run_episodes(policy, sc, prof, args.dynamics, args.episodes, args.seed)
        s = summarize(eps)
        oob = s["terminations"].get("out_of_bounds", 0) / args.episodes
        rows.append((s["tracking_success_rate"], 1.0 - oob, s["hold_ratio"], gains))
        print(
            f"{gains}: tracking {s['tracking_success_rate']:.3f} capture "
            f"{s['capture_rate']:.3f} out of bounds {oob:.3f} hold {s['hold_ratio']:.3f} "
            f"mean distance {s['mean_distance_m']:.0f} m ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    print("# best first:")
    for track, inb, hold, gains in sorted(rows, key=lambda r: r[:3], reverse=True):
        print(f"{gains}: tracking {track:.3f} in bounds {inb:.3f} hold {hold:.3f}")


if __name__ == "__main__":
    main()
