"""How much of its time the random target spends near the map's faces.

The paper's target is clipped to the map (it slides along a face it meets), so a UCAV
that holds it within the capture distance must often fly near a face too: cheap for a
point mass that can stop and turn at once, hard for a jet with a 1-2 km turn radius
under the ``terminate`` rule. Prints the share of target steps within each distance of
the nearest face over ``--episodes`` episodes of ``--scenario`` (level 3, 1000 steps).

Usage: ``python scripts/target_faces.py [--scenario explorer-f16] [--episodes 200]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fdm_explorer.evaluate import resolve  # noqa: E402
from fdm_explorer.sim import TrackingSim  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="explorer-f16")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sc, prof = resolve("kinematic", level=3, target="random", scenario=args.scenario)
    sim = TrackingSim(sc, prof, "kinematic", args.episodes)
    sim.reset(np.random.default_rng(args.seed))
    m = sc.map
    near = []
    for step in range(sc.episode.max_steps):
        sim.target.step(step * sim.tau_s, sim.ucav.pos_m, sim.rng)
        p = sim.target.pos_m
        near.append(np.column_stack([m.half_width_m - np.abs(p[:, 0]),
                                     m.half_width_m - np.abs(p[:, 1]), p[:, 2] - m.h_min_m,
                                     m.h_max_m - p[:, 2]]).min(axis=1))
    near = np.array(near)
    print(f"# {args.scenario}: random target at {sim.target.speed_mps:g} m/s, "
          f"{args.episodes} episodes x {sc.episode.max_steps} steps, seed {args.seed}")
    for d in (1.0, 500.0, 1000.0, 2000.0, 3000.0):
        print(f"target within {d:>6.0f} m of a map face: {np.mean(near <= d):6.1%} of steps")


if __name__ == "__main__":
    main()
