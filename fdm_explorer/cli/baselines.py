"""``fdm-explorer baselines``: every guidance policy (and a trained agent, ``--model``) on
the same episodes, side by side."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fdm_explorer.cli.common import evaluate_all
from fdm_explorer.cli.options import (
    MODEL_TASK_HELP,
    Once,
    add_command,
    apply_model_task,
    per_episode_option,
    scenario_options,
    shipped_scenario,
    workers_option,
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``baselines`` subcommand and its options."""
    p = add_command(subparsers, "baselines", "evaluate every guidance policy, side by side")
    scenario_options(p, shipped_scenario(), episodes=1000, scenario_help=MODEL_TASK_HELP)
    workers_option(p)
    per_episode_option(p)
    p.add_argument(
        "--model",
        action=Once,
        metavar="PATH",
        default=None,
        help="also fly this trained SAC agent (model .zip) on the same episodes, "
        "in the last column (default: none)",
    )
    out = p.add_mutually_exclusive_group()
    out.add_argument(
        "--markdown", action="store_true", help="print the table as Markdown (default: off)"
    )
    out.add_argument(
        "--json",
        action="store_true",
        help="print a JSON list, one object per policy (default: off)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Evaluate the baselines (then the agent) and print the table."""
    from fdm_explorer.policies.baselines import BASELINES
    from fdm_explorer.reports.tables import flown_in_words, metrics_table

    apply_model_task(args)
    out = evaluate_all(args, BASELINES, args.model)
    if args.json:
        print(json.dumps(out))
        return 0
    agent = f" and {args.model}" if args.model else ""
    print(f"baselines{agent}: {flown_in_words(out[0])}; {args.episodes} episodes each")
    print(metrics_table(out, markdown=args.markdown))
    return 0
