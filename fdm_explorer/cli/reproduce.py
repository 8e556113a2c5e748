"""``fdm-explorer reproduce``: the paper's experiment, SAC at each difficulty level over
several seeds against the random policy and the guidance baselines, in one Markdown
report (:mod:`fdm_explorer.experiments.reproduce`)."""

from __future__ import annotations

import argparse
import os
from typing import Any

from fdm_explorer.cli.common import check_output, check_work, experiment_config
from fdm_explorer.cli.options import (
    add_command,
    command_line,
    int_in,
    progress_bars,
    say,
    shipped_scenario,
)
from fdm_explorer.config import LEVELS, TARGET_MODELS, Scenario


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``reproduce`` subcommand and its options."""
    p = add_command(
        subparsers,
        "reproduce",
        "the paper's experiment: SAC at each difficulty "
        "level over several seeds against the random policy and the guidance "
        "baselines; one Markdown report",
    )
    reproduce_flags(p, shipped_scenario())
    p.set_defaults(func=run, argv=None)
    return p


def reproduce_flags(p: argparse.ArgumentParser, ex: Scenario) -> None:
    """The flags of ``reproduce`` (``ex``: the shipped scenario, whose target the help
    quotes)."""
    from fdm_explorer.experiments import reproduce as rep

    default = ", ".join(f"{k}: {v:,}" for k, v in rep.DEFAULT_STEPS.items())
    p.add_argument(
        "--levels",
        nargs="+",
        type=int,
        choices=[int(k) for k in LEVELS],
        default=[int(k) for k in LEVELS],
        metavar="LEVEL",
        help=f"difficulty levels, each once (default: {' '.join(LEVELS)})",
    )
    p.add_argument(
        "--seeds",
        type=int_in(1, rep.MAX_SEEDS),
        default=3,
        metavar="N",
        help="training seeds per level: seeds 0 to N-1 (default: %(default)s)",
    )
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--steps",
        type=int_in(1, 10**9),
        default=None,
        help=f"environment steps per run at every level (default: per level, {default})",
    )
    budget.add_argument(
        "--paper-scale",
        action="store_true",
        help=f"train {rep.PAPER_EPISODES:,} episodes' worth of steps per level, "
        "as the paper (hours per run; default: off)",
    )
    p.add_argument(
        "--episodes",
        type=int_in(1, rep.MAX_EPISODES),
        default=1000,
        help="held-out test episodes per policy and level (default: %(default)s)",
    )
    p.add_argument(
        "--test-seed",
        type=int_in(0, rep.MAX_TEST_SEED),
        default=0,
        help="seed of the test episodes (default: %(default)s)",
    )
    p.add_argument(
        "--target",
        choices=TARGET_MODELS,
        default=None,
        help=f"target motion (default: the scenario's, {ex.target.model})",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="TOML_OR_NAME",
        help="hyper-parameter file for every run, as train's (default: the "
        "project's settings); its level, seed and steps are reproduce's",
    )
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="NAME=VALUE",
        help="override settings of every run, as train's (after --config; default: none)",
    )
    p.add_argument(
        "--jobs",
        type=int_in(1, os.cpu_count() or 1),
        default=1,
        help="runs trained side by side: N > 1 runs them as Ray tasks on a local "
        "Ray of N CPUs (one per CPU core at most, each with one torch "
        "thread; no progress bars; continuable: rerun the command with the "
        "same --out-dir; needs pip install fdm-explorer[sweep]) "
        "(default: %(default)s, one after the other here)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="run the trainings as Ray tasks on this running cluster (auto, "
        "HOST:PORT, ray://HOST:PORT; --out-dir on a file system every node "
        "reaches; needs pip install fdm-explorer[sweep]) (default: this "
        "machine, --jobs at a time); continuable as --jobs N",
    )
    p.add_argument(
        "--retries",
        type=int_in(0, 100),
        default=2,
        metavar="K",
        help="with --address or --jobs N: attempts after a run's first failure "
        "(its worker "
        "killed, a node lost), each resuming from its last checkpoint "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--out-dir",
        default=None,
        metavar="DIR",
        help="new or empty folder of the runs and report.md; with --jobs N or "
        "--address also the folder of the same command, continued "
        "(default: runs/reproduce, numbered if taken)",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="training progress bars on stderr (default: when stderr is a terminal)",
    )


def run(args: argparse.Namespace) -> int:
    """Check the plan and the folder, train and evaluate every run, print the means."""
    from fdm_explorer.evaluation.runner import resolve
    from fdm_explorer.experiments import reproduce as rep
    from fdm_explorer.experiments.on_ray import check_continue_dir

    cfg = experiment_config(
        args,
        rep.PER_RUN_SETTINGS,
        "reproduce sets level, seed and steps "
        "per run (--levels, --seeds, --steps) and flies each level's cycle",
        target=args.target,
    )
    plan = rep.make_plan(
        cfg,
        levels=args.levels,
        seeds=args.seeds,
        steps=args.steps,
        paper_scale=args.paper_scale,
        episodes=args.episodes,
        test_seed=args.test_seed,
        jobs=args.jobs,
    )
    for level in plan.levels:
        sc, _ = resolve(
            cfg.dynamics, level, cfg.target, None, cfg.aircraft, cfg.scenario, cfg.boundary
        )
        check_work(plan.episodes, sc, cfg.dynamics)
    on_ray = args.address is not None or args.jobs > 1
    if args.address is not None and args.jobs != 1:
        raise ValueError(
            "--jobs sizes the local Ray: a cluster (--address) runs as many "
            "runs at a time as it has CPUs; leave --jobs out"
        )
    if on_ray:
        require_ray(args)
    if args.out_dir is None:
        out = rep.default_out_dir()
    elif on_ray:
        out = check_continue_dir(args.out_dir, plan.to_dict())
    else:
        out = rep.check_out_dir(args.out_dir)
    check_output(str(out / "report.md"), "--out-dir")
    say(f"{rep.describe(plan)}; writing {out}", prefix="reproduce")
    progress = progress_bars(args) and args.address is None
    command = command_line(args)
    res = rep.reproduce(
        plan,
        out,
        progress=progress,
        command=command,
        log=lambda line: say(line, prefix="reproduce"),
        address=args.address,
        retries=args.retries,
    )
    for e in res["levels"]:
        track, cap = (
            rep.fmt("rate", e["sac"][k]["mean"]) for k in ("tracking_success_rate", "capture_rate")
        )
        print(
            f"level {e['level']}: SAC tracking success {track}, capture {cap} (mean of "
            f"{len(e['runs'])} seeds)"
        )
    print(f"report: {out / 'report.md'} (results.json beside it; {res['wall_s']:.0f} s)")
    return 0


def require_ray(args: argparse.Namespace) -> None:
    """Ray is installed, or a one-line ``ValueError`` naming the flag that asked for it."""
    try:
        import ray  # noqa: F401
    except ImportError:
        flag = "--address" if args.address is not None else f"--jobs {args.jobs}"
        raise ValueError(
            f"{flag} runs the trainings as Ray tasks, and Ray is not installed: "
            "pip install fdm-explorer[sweep] (or leave --jobs and --address out "
            "to train one run after the other here)"
        ) from None
