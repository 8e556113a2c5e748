"""How the targets fly in the map: time near the faces, face contacts, specific force.

The paper's ``random`` target is clipped to the map (it slides along a face it meets):
a UCAV that holds it within the capture distance must often fly near a face too, cheap
for a point mass, hard for a jet with a 1-2 km turn radius under the ``terminate`` rule.
The F-16 task's ``random-aircraft`` target turns away from the faces within its own
limits instead (``fdm_explorer/sim/targets.py``). For each target this prints, over
``--episodes`` episodes of ``--scenario`` at level 3, flown as the evaluation flies them
(the same starts as ``fdm-explorer evaluate --seed``):

- the share of target steps within 1, 500, 1000, 2000 and 3000 m of the nearest face;
- face contacts: steps on a face (within 1 mm: clipped there) and episodes with one;
- the perpendicular specific force (lateral and normal, gravity included) each cycle
  achieved [g]: its 50th, 99th, 99.9th percentile and maximum, near a face (within
  500 m) and elsewhere;
- the speed's range [m/s].

Usage: ``python -m fdm_explorer.studies.target_faces [--scenario explorer-f16] [--episodes 1000]
[--targets random,random-aircraft] [--json PATH]``
"""

from __future__ import annotations

import argparse

import numpy as np

from fdm_explorer.config import TARGET_MODELS
from fdm_explorer.evaluation.runner import fly_target_alone
from fdm_explorer.files import atomic_write_text, dumps

NEAR_M = (1.0, 500.0, 1000.0, 2000.0, 3000.0)
#: A step ends "on a face" within this distance of it [m].
CONTACT_M = 1e-3


def summary(run: dict[str, np.ndarray]) -> dict[str, float]:
    near, force = run["near_m"], run["force_g"]
    out: dict[str, float] = {f"within_{d:g}_m": float(np.mean(near <= d)) for d in NEAR_M}
    on = near <= CONTACT_M
    out["contact_steps"] = int(on.sum())
    out["contact_episodes"] = int(on.any(axis=0).sum())
    for where, sel in (("near", near <= 500.0), ("elsewhere", near > 500.0)):
        vals = force[sel]  # (no step near a face: NaN, printed "-")
        for q in (50, 99, 99.9):
            out[f"force_p{q:g}_{where}_g"] = (
                float(np.percentile(vals, q)) if vals.size else float("nan")
            )
        out[f"force_max_{where}_g"] = float(vals.max()) if vals.size else float("nan")
    out["n_f"] = float(run["n_f"])
    out["speed_min_mps"] = float(run["speed_mps"].min())
    out["speed_max_mps"] = float(run["speed_mps"].max())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="explorer-f16")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--targets",
        default="random,random-aircraft",
        help=f"comma-separated target models ({', '.join(TARGET_MODELS)})",
    )
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    rows = {}
    for target in args.targets.split(","):
        rows[target] = summary(fly_target_alone(args.scenario, target, args.episodes, args.seed))
    print(
        f"# {args.scenario}, level 3: {args.episodes} episodes x 1000 steps, starts of "
        f"seed {args.seed} (python -m fdm_explorer.studies.target_faces --scenario {args.scenario} "
        f"--episodes {args.episodes} --seed {args.seed} --targets {args.targets})"
    )
    names = list(rows)
    print(f"{'':<34}" + "".join(f"{n:>17}" for n in names))
    for key in rows[names[0]]:
        vals = [rows[n][key] for n in names]
        fmt = (
            (lambda v: f"{v:>16.1%} ")
            if key.startswith("within")
            else (
                lambda v: (
                    f"{'-':>16} "
                    if v != v
                    else f"{v:>16.3f} "
                    if isinstance(v, float)
                    else f"{v:>16d} "
                )
            )
        )
        print(f"{key:<34}" + "".join(fmt(v) for v in vals))
    if args.json:
        # as json.dump wrote it (no trailing newline), atomically
        atomic_write_text(
            args.json,
            dumps(
                {
                    "scenario": args.scenario,
                    "episodes": args.episodes,
                    "seed": args.seed,
                    "targets": {
                        t: {k: (None if v != v else v) for k, v in r.items()}
                        for t, r in rows.items()
                    },
                },
                indent=1,
            ),
        )


if __name__ == "__main__":
    main()
