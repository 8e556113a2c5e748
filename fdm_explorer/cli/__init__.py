"""The ``fdm-explorer`` command line: ``demo``, ``evaluate``, ``baselines``, ``compare-dynamics``,
``replay``, ``train``, ``plot``, ``reproduce``, ``transfer``, ``sweep``, ``report``.

This module holds :func:`main` (the error contract of docs/cli.md: exit 2 for bad input,
1 for a failure while running, 130 on Ctrl-C, one line each; ``FDM_EXPLORER_TRACEBACK=1``
shows the traceback), the parser and :data:`COMMANDS`, the table of subcommand modules;
each of those (``cli/demo.py``...) has ``add_parser(subparsers)`` and ``run(args) -> int``.
The options several commands share (the scenario options, ``--json``, ``--json-out``,
``--figure``) are in :mod:`fdm_explorer.cli.options`, the checks made before anything
flies in :mod:`fdm_explorer.cli.common`."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import textwrap
from collections.abc import Sequence
from typing import NoReturn

from fdm_explorer import __version__
from fdm_explorer.cli import (
    baselines,
    compare,
    demo,
    evaluate,
    plot,
    replay,
    report,
    reproduce,
    sweep,
    train,
    transfer,
)
from fdm_explorer.cli.common import protect_inputs
from fdm_explorer.cli.demo import DEMO_BASELINE, DEMO_POLICY, DEMO_SCENARIO
from fdm_explorer.cli.options import (
    EPILOG,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    FORMATTER,
    TRACEBACK_ENV,
    int_text,
    say,
    shipped_scenario,
)

__all__ = [
    "COMMANDS",
    "DEMO_BASELINE",
    "DEMO_POLICY",
    "DEMO_SCENARIO",
    "TRACEBACK_ENV",
    "OneLineParser",
    "build_parser",
    "int_text",
    "main",
]

#: The subcommands, in the order ``--help`` lists them: each module's ``add_parser`` adds
#: its parser (whose ``func`` default is the module's ``run``).
COMMANDS = (
    demo,
    evaluate,
    baselines,
    compare,
    plot,
    replay,
    train,
    reproduce,
    transfer,
    sweep,
    report,
)

DESCRIPTION = """\
UCAV moving-target tracking (Chen et al., ICIG 2019, the "Explorer" map) on the paper's
kinematic point mass or JSBSim's F-16 flown by an acceleration autopilot.

Options left out take the scenario's values (the shipped scenario 'explorer': level
{level}, {target} target, map rule '{boundary}'; the jsbsim back end always flies
'terminate'). Run 'fdm-explorer COMMAND --help' for the options of a command."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``fdm-explorer`` argument parser: ``--version`` and the :data:`COMMANDS`."""
    ex = shipped_scenario()
    description = "\n\n".join(
        textwrap.fill(" ".join(par.split()), 88)
        for par in DESCRIPTION.format(
            level=ex.episode.level, target=ex.target.model, boundary=ex.map.boundary
        ).split("\n\n")
    )
    parser = OneLineParser(
        prog="fdm-explorer",
        description=description,
        epilog=EPILOG,
        formatter_class=FORMATTER,
        allow_abbrev=False,
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"fdm-explorer {__version__}",
        help="print the version and exit",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _is_worker_error(exc: BaseException) -> bool:
    parallel = sys.modules.get("fdm_explorer.envs.parallel")
    return parallel is not None and isinstance(exc, parallel.WorkerError)


def _is_jsbsim_error(exc: BaseException) -> bool:
    jsbsim = sys.modules.get("jsbsim")
    return jsbsim is not None and isinstance(exc, jsbsim.BaseError)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (see :data:`EPILOG`)."""
    traceback = os.environ.get(TRACEBACK_ENV, "") not in ("", "0")
    try:
        args = build_parser().parse_args(argv)
        protect_inputs(args)  # no output may name an input (before anything is written)
        if argv is not None and "argv" in vars(args):
            args.argv = list(argv)
        return int(args.func(args))
    except KeyboardInterrupt:
        if traceback:
            raise
        print("fdm-explorer: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError as exc:  # stdout closed early (``| head``): stop quietly
        if exc.filename is not None:  # a named output's reader went away: say so
            say(exc)
            return EXIT_FAILURE
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILURE
    except ValueError as exc:  # bad input: options, configuration, output paths
        if traceback:
            raise
        say(exc)
        return EXIT_USAGE
    except OSError as exc:  # the file system refused while running
        if traceback:
            raise
        say(exc)
        return EXIT_FAILURE
    except MemoryError as exc:
        if traceback:
            raise
        say(f"out of memory {exc}: use fewer --episodes")
        return EXIT_FAILURE
    except Exception as exc:
        if traceback:
            raise
        if _is_jsbsim_error(exc):
            say(f"JSBSim: {exc}")
        elif _is_worker_error(exc):
            say(exc)
        else:
            say(
                f"{type(exc).__name__}: {exc} (a bug: rerun with {TRACEBACK_ENV}=1 for the "
                "traceback and please report it)",
                prefix="internal error",
            )
        return EXIT_FAILURE


def console_main() -> int:
    """The ``fdm-explorer`` console script (and ``python -m fdm_explorer.cli``): :func:`main`,
    then, after a Ctrl-C, further ones ignored while the interpreter shuts down (joining
    workers, flushing logs) so that a second Ctrl-C cannot turn the one line and status 130
    into a traceback or a death by SIGINT."""
    status = main()
    if status == EXIT_INTERRUPTED:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return status
