"""Where and how the shipped F-16 agent leaves the map: the out-of-bounds episodes of its
held-out test, one line each.

Flies ``--model`` on ``--episodes`` episodes of ``--seed`` (the starts of ``fdm-explorer
evaluate --seed``) on JSBSim, recording every trajectory, and for each episode that ends
``out_of_bounds`` prints its index, when it ended, the face it crossed (east/west/north/
south side, floor or ceiling), the target's distance to that face then, the UCAV-target
distance, and the UCAV's speed and height. A summary line counts the faces.

Usage::

    python scripts/f16_oob_episodes.py [--model data/agents/sac-jsbsim-level3.zip]
                                       [--episodes 1000] [--seed 0] [--workers 2]
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from fdm_explorer.config import resolve
from fdm_explorer.evaluation.runner import PolicySource, run_episodes


def margins(pos: np.ndarray, half_width: float, floor: float, ceiling: float) -> dict[str, float]:
    """The distance [m] of ``pos`` (map frame, z the height) inside each face (< 0: beyond)."""
    x, y, z = pos
    return {
        "east": half_width - x,
        "west": half_width + x,
        "north": half_width - y,
        "south": half_width + y,
        "floor": z - floor,
        "ceiling": ceiling - z,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="data/agents/sac-jsbsim-level3.zip")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    scenario, profile = resolve(scenario="explorer-f16", dynamics="jsbsim")
    rows, trajs = run_episodes(
        PolicySource(model=args.model),
        scenario,
        profile,
        "jsbsim",
        args.episodes,
        args.seed,
        record=args.episodes,
        workers=args.workers,
    )
    m = scenario.map
    faces: Counter[str] = Counter()
    print("episode  end_s  face     target_to_face_m  distance_m  ucav_speed_mps  ucav_height_m")
    for i, (row, tr) in enumerate(zip(rows, trajs, strict=True)):
        if row.get("termination") != "out_of_bounds":
            continue
        a = tr.arrays()
        u, t = a["ucav_pos_m"][-1], a["target_pos_m"][-1]
        bounds = (m.half_width_m, m.h_min_m, m.h_max_m)
        mu = margins(u, *bounds)
        face = min(mu, key=mu.get)
        t_to_face = margins(t, *bounds)[face]
        speed = float(np.linalg.norm(a["vel_before_mps"][-1]))
        faces[face] += 1
        print(
            f"{i:7d}  {a['time_s'][-1]:5.1f}  {face:7s}  {t_to_face:16.0f}  "
            f"{a['distance_m'][-1]:10.0f}  {speed:14.1f}  {u[2]:13.0f}"
        )
    n = sum(faces.values())
    print(
        f"{n} of {len(rows)} episodes out of bounds: "
        + ", ".join(f"{k} {v}" for k, v in faces.most_common())
    )


if __name__ == "__main__":
    main()
