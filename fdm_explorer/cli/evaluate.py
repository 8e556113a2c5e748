"""``fdm-explorer evaluate``: one guidance policy, a trained agent (``--model``) or a
MAVLink peer (``--offboard``) over many episodes; with ground tools (``--mavlink``,
``--acmi``) the episodes fly one at a time in this process, streamed."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fdm_explorer.cli.common import (
    check_per_episode,
    check_work,
    evaluate_all,
    evaluate_one,
    ground_tools,
    load_model,
    resolve_options,
    say_live,
    write_per_episode,
)
from fdm_explorer.cli.options import (
    MODEL_TASK_HELP,
    Once,
    add_command,
    apply_model_task,
    ground_options,
    per_episode_option,
    say,
    scenario_options,
    shipped_scenario,
    workers_option,
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``evaluate`` subcommand and its options."""
    from fdm_explorer.policies.baselines import BASELINES

    p = add_command(
        subparsers, "evaluate", "evaluate one guidance policy or a trained agent over many episodes"
    )
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument(
        "--policy",
        choices=BASELINES,
        help="the guidance policy to fly (no default: give --policy, --model or --offboard)",
    )
    who.add_argument(
        "--model",
        action=Once,
        metavar="PATH",
        help="a trained SAC agent to fly instead, a model .zip (SAC.save) such as "
        "RUN_DIR/best_model.zip (no default)",
    )
    who.add_argument(
        "--offboard",
        action="store_true",
        help="fly the acceleration setpoints of a MAVLink peer instead (needs "
        "--mavlink; no default: give --policy, --model or --offboard)",
    )
    scenario_options(p, shipped_scenario(), episodes=100, scenario_help=MODEL_TASK_HELP)
    workers_option(p)
    per_episode_option(p)
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object instead of the table (default: off)",
    )
    ground_options(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Evaluate (batched, or live with ground tools) and print the summary."""
    from fdm_explorer.reports.tables import flown_in_words, metrics_table

    apply_model_task(args)
    if args.mavlink is None and args.acmi is None and not args.offboard:
        if (args.tlog, args.signing_key, args.speed, args.offboard_timeout) != (None,) * 4:
            ground_tools(args, *resolve_options(args, args.dynamics), args.dynamics)  # says why
        (s,) = evaluate_all(args, [args.policy] if args.policy else [], args.model)
    else:
        s = evaluate_live(args)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['policy']}: {flown_in_words(s)}; {s['episodes']} episodes in {s['wall_s']} s")
    print(metrics_table([s]))
    print("terminations:", s["terminations"])
    return 0


def evaluate_live(args: argparse.Namespace) -> dict[str, Any]:
    """``evaluate`` with ground tools: the episodes flown one at a time in this process,
    streamed."""
    sc, prof = resolve_options(args, args.dynamics)
    check_work(args.episodes, sc, args.dynamics)
    if args.workers not in (None, 1):
        raise ValueError(
            f"--workers {args.workers}: a live run (--mavlink, --acmi) flies in "
            "this process: leave --workers out"
        )
    if args.per_episode is not None:
        check_per_episode(args)
    agent = load_model(args.model) if args.model is not None else None
    with ground_tools(args, sc, prof, args.dynamics) as ground:
        if args.offboard:
            name, policy, model = "offboard", ground.policy(), None
        elif agent is not None:
            name, policy, model = agent.name, agent, args.model
        else:
            name, policy, model = args.policy, None, None
        ground.set_what(f"{name} on {args.dynamics}")
        say_live(args.episodes, sc, ground)
        s = evaluate_one(
            args,
            name,
            model,
            policy=policy,
            stream=ground.stream,
            keep_episodes=args.per_episode is not None,
        )
        for line in ground.summary():
            say(line, prefix="ground")
    if args.per_episode is not None:
        write_per_episode(args.per_episode, [s])
    return s
