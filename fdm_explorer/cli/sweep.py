"""``fdm-explorer sweep SWEEP.toml --out-dir DIR``: a grid of trainings and the baselines on
Ray, resumable, with retries, then its report (:mod:`fdm_explorer.sweeps`)."""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fdm_explorer.cli.options import (
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    TRACEBACK_ENV,
    add_command,
    int_in,
    say,
)
from fdm_explorer.sweeps.cluster import CONNECT_TIMEOUT_S, address_text
from fdm_explorer.sweeps.shipped import PRESETS

#: Most retries of one trial.
MAX_RETRIES = 100


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``sweep`` subcommand and its options."""
    presets = sorted(f.stem for f in PRESETS.glob("*.toml"))
    p = add_command(
        subparsers,
        "sweep",
        "run a sweep file's grid of trainings (each "
        "evaluated on held-out seeds) and its baselines on Ray, locally or on a "
        "cluster; rerun to continue it; then its report (needs "
        "pip install fdm-explorer[sweep])",
    )
    p.add_argument(
        "sweep",
        metavar="SWEEP",
        help="a sweep file (format: docs/sweeps.md) or the name of a shipped one "
        f"(fdm_explorer/sweeps/presets/: {', '.join(presets)})",
    )
    p.add_argument(
        "--out-dir",
        required=True,
        metavar="DIR",
        dest="out",
        help="the sweep's folder: new, empty, or this sweep's (continued); on a "
        "cluster a path every node reaches",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        type=address_text,
        help="join a running Ray cluster: auto, HOST:PORT or ray://HOST:PORT, "
        f"which must answer within {CONNECT_TIMEOUT_S:g} s (default: start "
        "a local Ray on --cpus and stop it at the end)",
    )
    p.add_argument(
        "--cpus",
        type=int_in(1, 4096),
        default=None,
        metavar="N",
        help=f"CPUs of the local Ray (default: this machine's, {os.cpu_count()})",
    )
    p.add_argument(
        "--retries",
        type=int_in(0, MAX_RETRIES),
        default=2,
        metavar="K",
        help="attempts after a trial's first failure, each resuming from its "
        "last checkpoint (default: %(default)s)",
    )
    p.add_argument(
        "--steps",
        type=int_in(1, 10**9),
        default=None,
        metavar="N",
        help="override the file's budget: N env steps per trial (kept in "
        "DIR/sweep.json; default: the file's [budget])",
    )
    p.add_argument(
        "--dashboard",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the local Ray's dashboard (default: Ray's: on where installed)",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a live status line on stderr (default: when stderr is a terminal; "
        "else one plain line per finished task)",
    )
    p.set_defaults(func=run, argv=None)
    return p


def continue_command(args: argparse.Namespace) -> str:
    """The command that continues this sweep (what Ctrl-C prints)."""
    cmd = ["fdm-explorer", "sweep", args.sweep, "--out-dir", args.out]
    for flag, value in (
        ("--address", args.address),
        ("--cpus", args.cpus),
        ("--retries", args.retries),
        ("--steps", args.steps),
    ):
        if value is not None:
            cmd += [flag, str(value)]
    return shlex.join(cmd)


def run(args: argparse.Namespace) -> int:
    """Check the file, every trial's configuration and the folder; lock the folder, reach
    Ray; then run what is left, write the table and the report. Nothing is written before
    every check passed; SIGTERM ends it as Ctrl-C does (status 143)."""
    from fdm_explorer.cli.train import sigterm_as_interrupt
    from fdm_explorer.sweeps.checks import check_trials
    from fdm_explorer.sweeps.execute import require
    from fdm_explorer.sweeps.grid import load_sweep

    require("ray")
    require("rliable")
    if args.address is not None and args.cpus is not None:
        raise ValueError("--cpus sizes a local Ray: a cluster (--address) has its own CPUs")
    sweep = load_sweep(args.sweep, steps=args.steps)
    check_trials(sweep, f"sweep file {args.sweep}")
    terms: list[int] = []
    try:
        with sigterm_as_interrupt(), _noting_sigterm(terms):
            return _locked(args, sweep, Path(args.out))
    except KeyboardInterrupt:
        if os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
            raise
        how = "terminated (SIGTERM)" if terms else "interrupted"
        print(
            f"fdm-explorer: {how}: finished trials are kept, unfinished ones resume from "
            f"their checkpoints; continue with: {continue_command(args)}",
            file=sys.stderr,
        )
        return EXIT_TERMINATED if terms else EXIT_INTERRUPTED


@contextmanager
def _noting_sigterm(terms: list[int]) -> Iterator[None]:
    """SIGTERM's handler (``sigterm_as_interrupt``'s) also notes it in ``terms``: Ray's
    ``wait`` turns any ``KeyboardInterrupt`` raised inside it into a plain one."""
    handler = signal.getsignal(signal.SIGTERM)
    if not callable(handler):  # (not the main thread: no handler was set)
        yield
        return

    def noted(signum: int, frame: Any) -> None:
        terms.append(signum)
        handler(signum, frame)

    signal.signal(signal.SIGTERM, noted)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, handler)


def cpus_per_trial(sweep: Any) -> str:
    """The CPUs the trials ask Ray for: ``"1"``, or a range (``"1-2"``) where an axis value
    asks its own."""
    from fdm_explorer.sweeps.grid import trial_cpus

    asks = sorted({trial_cpus(sweep, t) for t in sweep.trials} or {sweep.cpus})
    return str(asks[0]) if asks[0] == asks[-1] else f"{asks[0]}-{asks[-1]}"


def _locked(args: argparse.Namespace, sweep: Any, out: Path) -> int:
    """The sweep, holding its folder's lock (removed with what it made when the sweep is
    refused before writing)."""
    from fdm_explorer.sweeps.execute import run_sweep
    from fdm_explorer.sweeps.folder import SweepLock, check_out, write_out
    from fdm_explorer.sweeps.progress import View

    overrides = {"steps": args.steps} if args.steps is not None else {}
    lock = SweepLock(out)
    wrote = False

    def start() -> None:  # every check passed, Ray reached
        nonlocal wrote
        wrote = True
        write_out(out, sweep, overrides)
        say(
            f"{sweep.name}: {len(sweep.trials)} trials, "
            f"{len(sweep.trials) and len(sweep.tasks()) * len(sweep.baselines)} baseline "
            f"evaluations; {cpus_per_trial(sweep)} CPU(s) per trial; writing {out}",
            prefix="sweep",
        )

    view = None
    try:
        check_out(out, sweep, overrides)
        view = View(live=args.progress)
        tally = run_sweep(
            sweep,
            out,
            address=args.address,
            cpus=args.cpus,
            retries=args.retries,
            dashboard=args.dashboard,
            view=view,
            start=start,
            note=lambda text: say(text, prefix="sweep"),
        )
        view.close()
        from fdm_explorer.sweeps.report import write_report

        report = write_report(out, warn=lambda text: say(text, prefix="warning"))
    finally:
        if view is not None:
            view.close()
        lock.release(undo=not wrote)
    print(
        f"{tally.done} trained or evaluated now, {tally.skipped} finished before, "
        f"{tally.failed} failed, {tally.retried} retried; results: {out / 'results.csv'}; "
        f"report: {report}"
    )
    return EXIT_FAILURE if tally.failed else 0
