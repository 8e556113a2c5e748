"""``fdm-explorer plot``: the figures of a training run directory."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from fdm_explorer.cli.options import MAX_SEED, add_command, int_in


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``plot`` subcommand and its options."""
    from fdm_explorer.reports.figures import FIGURES, MAX_PLOT_EPISODES

    p = add_command(
        subparsers,
        "plot",
        "draw the figures of a training run directory as PNG: " + ", ".join(FIGURES),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="what fdm-explorer train wrote")
    p.add_argument(
        "--out-dir",
        default=None,
        metavar="DIR",
        help="folder of the figures (default: RUN_DIR/figures)",
    )
    p.add_argument(
        "--episodes",
        type=int_in(1, MAX_PLOT_EPISODES),
        default=3,
        help="evaluation episodes the run's model flies for the trajectory "
        f"figure, 1 to {MAX_PLOT_EPISODES} (default: %(default)s)",
    )
    p.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=0,
        help="seed of those (held-out) episodes (default: %(default)s)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Draw the run's figures and list them."""
    from fdm_explorer.cli.common import check_output
    from fdm_explorer.reports.figures import FIGURES, plot_run

    if args.out_dir is not None:  # a folder that cannot be made: exit 2, before flying
        if Path(args.out_dir).exists() and not Path(args.out_dir).is_dir():
            raise ValueError(f"--out-dir {args.out_dir!r} is a file, not a folder")
        try:
            check_output(str(Path(args.out_dir) / FIGURES[0]), "--out-dir")
        except ValueError as exc:
            why = str(exc).split(" cannot be written ", 1)[-1]
            raise ValueError(f"--out-dir {args.out_dir!r} cannot be written {why}") from None
    t0 = time.perf_counter()
    paths = plot_run(args.run_dir, args.out_dir, episodes=args.episodes, seed=args.seed)
    print(f"figures of {args.run_dir} ({time.perf_counter() - t0:.1f} s):")
    for path in paths:
        print(f"  {path}")
    return 0
