"""The F-16 task's results table, from the shipped JSBSim agent's report.

Reads ``data/agents/sac-jsbsim-level3.json`` (written by ``scripts/make_jsbsim_agent.py``:
the agent and every baseline on the same held-out JSBSim episodes) and prints one
Markdown row per policy: tracking success with its 95 % Wilson interval, capture, out of
bounds, hold ratio, mean distance and the worst |nz|, then the agent against the best
guidance law on the same episodes (McNemar's exact test and a paired bootstrap interval,
the report's ``paired``). Every number is the report's; the intervals say how far the
episodes' spread reaches (1000 episodes: about +-2 points).

Usage: ``python -m fdm_explorer.studies.f16_results [--report data/agents/sac-jsbsim-level3.json]
[--pipeline]`` (``--pipeline``: also the stages that made the agent and its validation).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from fdm_explorer.reports.paired import in_words
from fdm_explorer.reports.summary import termination_share, wilson_interval

ROOT = Path(__file__).resolve().parents[2]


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
    paired = report.get("paired")
    if paired:
        best = next(iter(paired.values()))
        out += ["", in_words(best) + "."]
        laws: dict[str, Any] = next(iter(report.get("paired_laws", {}).values()), {})
        if best["b"] != "pursuit-bound" and "pursuit-bound" in laws:
            out += ["", in_words(laws["pursuit-bound"]) + "."]
    return "\n".join(out)


def pipeline_table(report: dict) -> str:
    """The stages that made the agent (the report's ``pipeline``) and its validation
    curve (``validation``: the run's periodic held-out evaluations, never test episodes)."""
    out = [
        "| stage | command | starts from | env steps | wall time [s] |",
        "|---|---|---|---:|---:|",
    ]
    for st in report.get("pipeline", []):
        init = st["init_model"]["path"] if st["init_model"] else "fresh networks"
        out.append(
            f"| {st['name']} | `{st['command']}` | {init} | {st['steps']:,} | {st['wall_s']:.0f} |"
        )
    v = report["validation"]
    out += [
        "",
        f"Validation ({v['episodes']} episodes of seed {v['seed']} at each evaluation; "
        f"`best_model.zip` is the one at {report['best_model']['timesteps']:,} steps):",
        "",
        "| env steps | tracking success | capture | out of bounds | MAR |",
        "|---:|---:|---:|---:|---:|",
    ]
    for e in v["history"]:
        oob = e["terminations"].get("out_of_bounds", 0) / v["episodes"]
        out.append(
            f"| {e['timesteps']:,} | {e['tracking_success_rate']:.1%} | "
            f"{e['capture_rate']:.1%} | {oob:.1%} | {e['mar']:.3f} |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--report", default=str(ROOT / "data" / "agents" / "sac-jsbsim-level3.json"))
    ap.add_argument(
        "--pipeline", action="store_true", help="also the pipeline's stages and validation"
    )
    args = ap.parse_args()
    rep = json.loads(Path(args.report).read_text())
    print(
        f"{rep['test_episodes']} held-out JSBSim episodes of {rep['config']['scenario']} "
        f"(level {rep['config']['level']}, target {rep['config']['target']}, seed "
        f"{rep['test_seed']}), every policy on the same episodes:\n"
    )
    print(table(rep))
    if args.pipeline:
        print()
        print(pipeline_table(rep))


if __name__ == "__main__":
    main()
