"""``fdm-explorer train``: a Soft Actor-Critic agent (stable-baselines3) trained with
checkpoints, held-out evaluations and TensorBoard logs, or a run resumed (``--resume``).

Each training setting's option is made from :class:`~fdm_explorer.learning.settings.TrainConfig`'s
field metadata (:func:`fdm_explorer.learning.settings.add_arguments`: the setting declared
once); :data:`TRAIN_FLAGS` maps those options onto the settings. The run's own options
(``--config``, ``--resume``...) are declared in :func:`train_flags`.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fdm_explorer.cli.options import (
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    TRACEBACK_ENV,
    add_command,
    command_line,
    progress_bars,
    shipped_scenario,
)
from fdm_explorer.config import Scenario
from fdm_explorer.learning.settings import FLAGS as TRAIN_FLAGS  # flag dest -> setting


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``train`` subcommand and its options."""
    p = add_command(
        subparsers,
        "train",
        "train a Soft Actor-Critic agent (stable-baselines3): "
        "checkpoints, held-out evaluation, TensorBoard",
    )
    train_flags(p, shipped_scenario())
    p.set_defaults(func=run, argv=None)
    return p


def train_flags(p: argparse.ArgumentParser, ex: Scenario) -> None:
    """The flags of ``train``: the settings' options from their metadata, then the run's
    (``ex``: the shipped scenario, whose target the help quotes)."""
    from fdm_explorer.learning.settings import add_arguments

    add_arguments(p, ex)  # one option per setting, from TrainConfig's field metadata
    p.add_argument(
        "--config",
        default=None,
        metavar="TOML_OR_NAME",
        help="hyper-parameter file: flat TOML keys named as the settings (a run's "
        "config.toml, or a shipped set: sb3-defaults) (default: none, the "
        "project's settings)",
    )
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="NAME=VALUE",
        help="override settings, e.g. learning_rate=1e-3 net_arch=[64,64] "
        "(after --config, before the named flags) (default: none)",
    )
    p.add_argument(
        "--run-dir",
        default=None,
        metavar="DIR",
        help="run directory to create (default: runs/sac-<dynamics>-level<L>-"
        "<target>-seed<S>, numbered if taken)",
    )
    p.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue this run from its last checkpoint to its total steps "
        "(default: start a new run)",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar on stderr (default: when stderr is a terminal)",
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as one JSON object (default: off)"
    )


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
    from fdm_explorer.learning.settings import changes_from_args

    flags = changes_from_args(args)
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


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler's or ``docker stop``'s) during a training: ended as Ctrl-C is."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``) in this process while
    the block runs: the run stops as at Ctrl-C (the last checkpoint kept). Only in the main
    thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _stopped(run_dir: Path, exc: KeyboardInterrupt) -> int:
    """The one stderr line of a training stopped by Ctrl-C or SIGTERM (how to go on from
    its last checkpoint, if it has one); the exit status, 130 or 143."""
    from fdm_explorer.learning import train as training

    terminated = isinstance(exc, Terminated)
    found = training.latest_checkpoint(run_dir) if run_dir.is_dir() else None
    how = "terminated (SIGTERM)" if terminated else "interrupted"
    resume = f"fdm-explorer train --resume {shlex.quote(str(run_dir))}"
    print(
        f"fdm-explorer: {how}"
        + (
            f": continue the training from step {found[1]['timesteps']:,} with: {resume}"
            if found is not None
            else f" before the first checkpoint: train it again from step 0 with: {resume}"
            if (run_dir / "config.toml").is_file()
            else " before anything was written: run the same command again"
        ),
        file=sys.stderr,
    )
    return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED


def run(args: argparse.Namespace) -> int:
    """Train (or resume) and print where the run went."""
    from fdm_explorer.learning import train as training

    progress = progress_bars(args)
    t0 = time.perf_counter()
    if args.resume is not None:
        given = [
            f"--{k.replace('_', '-')}"
            for k in TRAIN_FLAGS
            if k != "steps" and getattr(args, k) is not None
        ]
        if args.config or args.hyperparams or args.run_dir or given:
            raise ValueError(
                "--resume continues a run with its own configuration: only "
                "--steps (a new total) may be given with it, not "
                + " ".join(
                    given
                    + [
                        f
                        for f, v in (
                            ("--config", args.config),
                            ("--hyperparams", args.hyperparams),
                            ("--run-dir", args.run_dir),
                        )
                        if v
                    ]
                )
            )
        run_dir = Path(args.resume)
    else:
        cfg = train_config(args)
        run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(cfg)
    try:
        with sigterm_as_interrupt():
            if args.resume is not None:
                result = training.resume(
                    run_dir, steps=args.steps, progress=progress, command=command_line(args)
                )
            else:
                command = command_line(args)
                result = training.train(cfg, run_dir, progress=progress, command=command)
    except KeyboardInterrupt as exc:
        if os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
            raise
        return _stopped(run_dir, exc)
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    if args.json:
        print(json.dumps(result, default=str))
        return 0
    best = result["best"] or {}
    print(
        f"trained {result['timesteps']:,} steps ({result['episodes']} episodes, "
        f"{result['gradient_steps']:,} gradient steps)"
        + (
            " (stopped: max_wall_s)"
            if result["out_of_time"]
            else " (stopped at --stop-tracking)"
            if result["stopped_early"]
            else ""
        )
    )
    print(
        f"wall clock: {result['wall_s']:.1f} s this command; the run's training "
        f"{result['train_wall_s']:.1f} s + validation {result['eval_wall_s']:.1f} s "
        + ("since it began " if args.resume is not None else "")
        + "(run.json's result: train_wall_s, eval_wall_s)"
    )
    if best:
        print(
            f"best held-out evaluation at {best['timesteps']:,} steps: tracking success "
            f"{best['tracking_success_rate']:.1%}, capture {best['capture_rate']:.1%}"
        )
    print(
        f"run directory: {run_dir}  (models: best_model.zip, final_model.zip; "
        f"tensorboard --logdir {run_dir / 'tb'})"
    )
    return 0
