"""Does the F-16's kinematic twin predict JSBSim's tracking results? One table.

For ``pursuit-speed``, ``pursuit-bound`` and a trained agent (``--model``), on the same
episodes of the F-16 task (``--scenario``, default ``explorer-f16``: the twin is its
kinematic default aircraft ``f16-twin``, JSBSim flies ``f16``), it prints tracking
success, capture and out-of-bounds rates on the twin and on JSBSim and the twin's
difference in percentage points (twin - JSBSim). JSBSim's numbers come from
``--jsbsim-cache`` when given (the format of ``runs/jsbsim-evaluations.json``: ``rows`` ->
policy name -> the summary of :func:`fdm_explorer.protocol.evaluate_spec`, the agent's key
starting with ``agent:``), else they are flown here.

Usage::

    python -m fdm_explorer.studies.twin_vs_jsbsim --model runs/f16-ft/best_model.zip \\
        [--episodes 1000] [--seed 0] [--jsbsim-cache runs/jsbsim-evaluations.json] \\
        [--jsbsim-episodes N] [--workers 1] [--json out.json]

``--jsbsim-episodes``: fewer JSBSim episodes (the first N of the same seed) when no cache
is given. A cached row must have been flown on the same seed, and its own count is reported.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from fdm_explorer.files import write_json
from fdm_explorer.learning.finetune import file_sha256
from fdm_explorer.protocol import EvalSpec, evaluate_spec
from fdm_explorer.reports.regenerate import JSBSIM_CODE, digest
from fdm_explorer.reports.summary import termination_share

BASELINES = ("pursuit-speed", "pursuit-bound")


def rates(summary: dict) -> dict[str, float]:
    """Tracking success, capture and out-of-bounds rates of one evaluation summary."""
    return {
        "tracking": summary["tracking_success_rate"],
        "capture": summary["capture_rate"],
        "out_of_bounds": termination_share(summary, "out_of_bounds"),
        "episodes": summary["episodes"],
    }


def cached_row(cache: dict, key: str, seed: int, where: str) -> dict:
    """The cache's summary for ``key`` (a baseline, or ``agent:<sha256>`` for the agent's
    row; ``agent:`` for its only agent row)."""
    rows = cache.get("rows", {})
    if key == "agent:":
        agents = [k for k in rows if k.startswith("agent:")]
        if len(agents) != 1:
            raise SystemExit(f"{where}: need exactly one 'agent:' row, found {agents}")
        key = agents[0]
    if key not in rows:
        raise SystemExit(f"{where}: no row {key!r} (rows: {', '.join(rows)})")
    row = rows[key]
    if "seed" in row and int(row["seed"]) != seed:
        raise SystemExit(f"{where}: row {key!r} was flown on seed {row['seed']}, not {seed}")
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, required=True, help="the agent's zip")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenario", default="explorer-f16")
    ap.add_argument("--jsbsim-cache", type=Path, default=None)
    ap.add_argument(
        "--jsbsim-episodes",
        type=int,
        default=None,
        help="JSBSim episodes flown here (default --episodes)",
    )
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = ap.parse_args()
    cache = json.loads(args.jsbsim_cache.read_text()) if args.jsbsim_cache else None
    code = (cache or {}).get("key", {}).get("code_sha256")
    if code is not None and code != digest(JSBSIM_CODE):
        raise SystemExit(
            f"{args.jsbsim_cache}: its rows were flown by other code than this checkout's "
            "(run python scripts/make_jsbsim_agent.py --refly first)"
        )
    policies: list[tuple[str, str, str | None]] = [(name, name, None) for name in BASELINES]
    policies.append((f"agent:{args.model}", "sac", str(args.model)))
    out: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for label, policy, model in policies:
        spec = EvalSpec(
            policy, scenario=args.scenario, seed=args.seed, model=model, workers=args.workers
        )
        twin = rates(evaluate_spec(replace(spec, dynamics="kinematic", episodes=args.episodes)))
        if cache is not None:
            key = f"agent:{file_sha256(Path(model))}" if model is not None else label
            jsb = rates(cached_row(cache, key, args.seed, str(args.jsbsim_cache)))
        else:
            episodes = args.jsbsim_episodes or args.episodes
            jsb = rates(evaluate_spec(replace(spec, dynamics="jsbsim", episodes=episodes)))
        out.append({"policy": label, "twin": twin, "jsbsim": jsb})
        print(
            f"  {label}: twin {twin['tracking']:.1%} ({time.perf_counter() - t0:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
    print(
        f"scenario {args.scenario}, seed {args.seed}; twin {args.episodes} episodes, JSBSim "
        + ("from " + str(args.jsbsim_cache) if cache is not None else "flown here")
    )
    head = (
        f"{'policy':<34} {'eps twin/jsb':>13} | {'tracking twin/jsb (diff)':>25} | "
        f"{'capture twin/jsb (diff)':>24} | {'out of bounds twin/jsb':>22}"
    )
    print(head)
    print("-" * len(head))
    for r in out:
        t, j = r["twin"], r["jsbsim"]

        def cell(key: str, t=t, j=j) -> str:
            return f"{t[key]:6.1%} / {j[key]:6.1%} ({100 * (t[key] - j[key]):+5.1f})"

        print(
            f"{r['policy']:<34} {t['episodes']:>6}/{j['episodes']:<6} | {cell('tracking'):>25} "
            f"| {cell('capture'):>24} | {t['out_of_bounds']:9.1%} / {j['out_of_bounds']:6.1%}"
        )
    if args.json is not None:
        write_json(args.json, {"scenario": args.scenario, "seed": args.seed, "rows": out})


if __name__ == "__main__":
    main()
