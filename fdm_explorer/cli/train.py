"""``fdm-explorer train``: a Soft Actor-Critic agent (stable-baselines3) trained with
checkpoints, held-out evaluations and TensorBoard logs, or a run resumed (``--resume``).

The flags are declared in one place, :func:`train_flags`; :data:`TRAIN_FLAGS` maps those
that name a training setting onto :class:`~fdm_explorer.learning.train.TrainConfig`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from fdm_explorer.cli.options import (
    MAX_SEED,
    add_command,
    command_line,
    int_in,
    progress_bars,
    shipped_scenario,
    tau_seconds,
)
from fdm_explorer.config import BOUNDARY_RULES, DYNAMICS, LEVELS, TARGET_MODELS, Scenario


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``train`` subcommand and its options."""
    p = add_command(subparsers, "train", "train a Soft Actor-Critic agent (stable-baselines3): "
                    "checkpoints, held-out evaluation, TensorBoard")
    train_flags(p, shipped_scenario())
    p.set_defaults(func=run, argv=None)
    return p


def train_flags(p: argparse.ArgumentParser, ex: Scenario) -> None:
    """The flags of ``train``, all declared here (``ex``: the shipped scenario, whose
    target the help quotes; the other defaults quoted are :class:`TrainConfig`'s)."""
    from fdm_explorer.learning.train import SELECT_ON, TrainConfig

    d = TrainConfig()
    p.add_argument("--dynamics", choices=DYNAMICS, default=None,
                   help=f"dynamics back end (default: {d.dynamics})")
    p.add_argument("--level", type=int, choices=[int(k) for k in LEVELS], default=None,
                   help=f"difficulty level (default: {d.level})")
    p.add_argument("--target", choices=TARGET_MODELS, default=None,
                   help=f"target motion (default: the scenario's, {ex.target.model})")
    p.add_argument("--scenario", default=None, metavar="NAME_OR_TOML",
                   help=f"scenario name or TOML path (default: {d.scenario})")
    p.add_argument("--tau", type=tau_seconds, default=None, metavar="SECONDS",
                   help="operating cycle [s], overrides --level's (setting cycle_s; default: the "
                        "level's)")
    p.add_argument("--boundary", choices=BOUNDARY_RULES, default=None,
                   help="map rule (default: the scenario's)")
    p.add_argument("--aircraft", default=None, metavar="NAME_OR_TOML",
                   help="aircraft profile (default: the back end's)")
    p.add_argument("--seed", type=int_in(0, MAX_SEED), default=None,
                   help=f"seed of the networks, the warm-up and the training episodes "
                        f"(default: {d.seed})")
    p.add_argument("--steps", type=int_in(1, 10**9), default=None,
                   help=f"environment steps in total (default: {d.steps:,}); with --resume "
                        "a new total")
    p.add_argument("--n-envs", type=int_in(1, 4096), default=None,
                   help=f"episodes stepped together (default: {d.n_envs})")
    p.add_argument("--workers", type=int_in(1, 4096), default=None, metavar="N",
                   help="processes stepping the --n-envs episodes, at most n_envs; worth it "
                        "for jsbsim; the episodes depend on (seed, N) (default: "
                        f"{d.workers}, in this process)")
    p.add_argument("--eval-every", type=int_in(0, 10**9), default=None, metavar="STEPS",
                   help=f"held-out evaluation every STEPS steps, 0: none (default: "
                        f"{d.eval_every:,})")
    p.add_argument("--eval-episodes", type=int_in(1, 100_000), default=None,
                   help=f"episodes per evaluation (default: {d.eval_episodes})")
    p.add_argument("--checkpoint-every", type=int_in(0, 10**9), default=None,
                   metavar="STEPS", help=f"checkpoint (model, replay buffer, RNG states) every "
                                         f"STEPS steps (default: {d.checkpoint_every:,})")
    p.add_argument("--stop-tracking", type=float, default=None, metavar="RATE",
                   help="stop once a held-out evaluation reaches this tracking-success rate "
                        "(default: train all --steps)")
    p.add_argument("--select-on", default=None, choices=tuple(SELECT_ON),
                   help="what picks best_model.zip among the held-out evaluations, compared "
                        "first (then tracking success, MAR): "
                        + ", ".join(f"{k} ({v[0]})" for k, v in SELECT_ON.items())
                        + f" (default: {d.select_on})")
    p.add_argument("--init-model", default=None, metavar="PATH",
                   help="fine-tune: start from this trained SAC model .zip (networks, their "
                        "optimiser states, entropy coefficient; its warm-up flies that "
                        "policy; spaces and net_arch must match) (default: fresh networks)")
    p.add_argument("--config", default=None, metavar="TOML_OR_NAME",
                   help="hyper-parameter file: flat TOML keys named as the settings (a run's "
                        "config.toml, or a shipped set: sb3-defaults) (default: none, the "
                        "project's settings)")
    p.add_argument("--hyperparams", nargs="+", default=None, metavar="NAME=VALUE",
                   help="override settings, e.g. learning_rate=1e-3 net_arch=[64,64] "
                        "(after --config, before the named flags) (default: none)")
    p.add_argument("--run-dir", default=None, metavar="DIR",
                   help="run directory to create (default: runs/sac-<dynamics>-level<L>-"
                        "<target>-seed<S>, numbered if taken)")
    p.add_argument("--resume", default=None, metavar="RUN_DIR",
                   help="continue this run from its last checkpoint to its total steps "
                        "(default: start a new run)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    p.add_argument("--json", action="store_true",
                   help="print the result as one JSON object (default: off)")


#: ``train`` options that map onto a training setting (flag dest -> TrainConfig name).
TRAIN_FLAGS = {"dynamics": "dynamics", "level": "level", "target": "target",
               "scenario": "scenario", "boundary": "boundary", "aircraft": "aircraft",
               "tau": "cycle_s", "seed": "seed", "steps": "steps", "n_envs": "n_envs",
               "eval_every": "eval_every", "eval_episodes": "eval_episodes",
               "checkpoint_every": "checkpoint_every", "stop_tracking": "stop_tracking",
               "workers": "workers", "init_model": "init_model", "select_on": "select_on"}


def train_config(args: argparse.Namespace) -> Any:
    """Defaults < ``--config`` < ``--hyperparams`` < the named flags given."""
    from fdm_explorer.learning.train import config_from, load_config, parse_override

    cfg = load_config(args.config) if args.config else config_from()
    if args.hyperparams:
        changes: dict[str, Any] = {}
        for text in args.hyperparams:
            name, value = parse_override(text)
            changes[name] = value
        cfg = config_from(cfg, **changes)
    flags = {TRAIN_FLAGS[k]: v for k, v in vars(args).items() if k in TRAIN_FLAGS
             and v is not None}
    return config_from(cfg, **flags) if flags else cfg


def default_run_dir(cfg: Any, root: Path = Path("runs")) -> Path:
    """``runs/sac-<dynamics>-level<L>-<target>-seed<S>``, with ``-2``, ``-3``... appended
    when that run exists (as the RL Zoo numbers its log folders)."""
    name = f"sac-{cfg.dynamics}-level{cfg.level}-{cfg.target or 'scenario'}-seed{cfg.seed}"
    path, k = root / name, 1
    while path.exists() and (not path.is_dir() or any(path.iterdir())):
        k += 1
        path = root / f"{name}-{k}"
    return path


def run(args: argparse.Namespace) -> int:
    """Train (or resume) and print where the run went."""
    from fdm_explorer.learning import train as training

    progress = progress_bars(args)
    t0 = time.perf_counter()
    if args.resume is not None:
        given = [f"--{k.replace('_', '-')}" for k in TRAIN_FLAGS
                 if k != "steps" and getattr(args, k) is not None]
        if args.config or args.hyperparams or args.run_dir or given:
            raise ValueError("--resume continues a run with its own configuration: only "
                             "--steps (a new total) may be given with it, not "
                             + " ".join(given + [f for f, v in (("--config", args.config),
                                        ("--hyperparams", args.hyperparams),
                                        ("--run-dir", args.run_dir)) if v]))
        run_dir = Path(args.resume)
    else:
        cfg = train_config(args)
        run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(cfg)
    try:
        if args.resume is not None:
            result = training.resume(run_dir, steps=args.steps, progress=progress)
        else:
            command = command_line(args)
            result = training.train(cfg, run_dir, progress=progress, command=command)
    except KeyboardInterrupt:
        found = training.latest_checkpoint(run_dir) if run_dir.is_dir() else None
        if found is not None:
            print(f"fdm-explorer: training interrupted; continue it from step "
                  f"{found[1]['timesteps']:,} with: fdm-explorer train --resume {run_dir}",
                  file=sys.stderr)
        raise
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    if args.json:
        print(json.dumps(result, default=str))
        return 0
    best = result["best"] or {}
    print(f"trained {result['timesteps']:,} steps ({result['episodes']} episodes, "
          f"{result['gradient_steps']:,} gradient steps) in {result['wall_s']:.0f} s"
          + (" (stopped: max_wall_s)" if result["out_of_time"] else " (stopped at "
             "--stop-tracking)" if result["stopped_early"] else ""))
    if best:
        print(f"best held-out evaluation at {best['timesteps']:,} steps: tracking success "
              f"{best['tracking_success_rate']:.1%}, capture {best['capture_rate']:.1%}")
    print(f"run directory: {run_dir}  (models: best_model.zip, final_model.zip; "
          f"tensorboard --logdir {run_dir / 'tb'})")
    return 0
