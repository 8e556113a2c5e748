"""The F-16 task's results table, from the shipped JSBSim agent's report.

Reads ``data/agents/sac-jsbsim-level3.json`` (written by ``scripts/make_jsbsim_agent.py``:
the agent and every baseline on the same held-out JSBSim episodes) and prints one
Markdown row per policy: tracking success with its 95 % Wilson interval, capture, out of
bounds, hold ratio, mean distance and the worst |nz|. Every number is the report's; the
intervals say how far the episodes' spread reaches (1000 episodes: about +-2 points).

Usage: ``python scripts/f16_results.py [--report data/agents/sac-jsbsim-level3.json]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fdm_explorer.reports.summary import termination_share, wilson_interval

ROOT = Path(__file__).resolve().parents[1]


def table(report: dict) -> str:
    rows = next(iter(report["evaluations"].values()))
    out = [
        "| policy | tracking success [95 % CI] | capture | out of bounds | hold ratio | "
        "mean distance [m] | worst abs nz [g] |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        n = r["episodes"]
        lo, hi = wilson_interval(r["tracking_success_rate"], n)
        oob = termination_share(r, "out_of_bounds")
        out.append(
            f"| {r['policy']} | {r['tracking_success_rate']:.1%} [{lo:.1%}, {hi:.1%}] | "
            f"{r['capture_rate']:.1%} | {oob:.1%} | {r['hold_ratio']:.3f} | "
            f"{r['mean_distance_m']:.0f} | {r['nz_max_abs']:.2f} |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--report", default=str(ROOT / "data" / "agents" / "sac-jsbsim-level3.json"))
    args = ap.parse_args()
    rep = json.loads(Path(args.report).read_text())
    print(
        f"{rep['test_episodes']} held-out JSBSim episodes of {rep['config']['scenario']} "
        f"(level {rep['config']['level']}, target {rep['config']['target']}, seed "
        f"{rep['test_seed']}), every policy on the same episodes:\n"
    )
    print(table(rep))


if __name__ == "__main__":
    main()
