"""The options several ``fdm-explorer`` commands share, and the argparse types they parse
with: the scenario options, ``--workers``, the ground-tool options, integers in exponent
form (:func:`int_text`, :func:`int_in`) and the operating cycle (:func:`tau_seconds`).

A subcommand module adds its parser with :func:`add_command` (the common epilog and
format) and declares its own options beside its ``run``.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from functools import lru_cache
from typing import Any

from fdm_explorer import ENV_IDS
from fdm_explorer.config import BOUNDARY_RULES, DYNAMICS, LEVELS, TARGET_MODELS, Scenario
from fdm_explorer.config.schema import (  # noqa: F401 (the CLI's types)
    int_in,
    int_text,
    positive_number,
    tau_seconds,
)

#: Most episodes one command flies per policy and back end.
MAX_EPISODES = 100_000
#: Seeds accepted by ``--seed`` (unsigned 32 bit).
MAX_SEED = 2**32 - 1
#: Set to 1 to see the Python traceback of any error.
TRACEBACK_ENV = "FDM_EXPLORER_TRACEBACK"
#: Exit statuses.
EXIT_USAGE, EXIT_FAILURE, EXIT_INTERRUPTED = 2, 1, 130
#: The exit status of a ``train`` ended by SIGTERM (128 + 15, as the signal's own).
EXIT_TERMINATED = 143

EPILOG = f"""\
exit status: 0 done, 2 bad input (one line on stderr), 1 a failure while running,
130 interrupted (143: train or sweep given SIGTERM). Set {TRACEBACK_ENV}=1 to see the
Python traceback of an error."""

#: The help of every subcommand is laid out as written.
FORMATTER = argparse.RawDescriptionHelpFormatter


@lru_cache(maxsize=1)
def shipped_scenario() -> Scenario:
    """The shipped scenario ``explorer``, whose values the help texts quote as defaults."""
    from fdm_explorer.config import load_scenario

    return load_scenario("explorer")


class Once(argparse.Action):
    """An option that may be given once: a second value is refused (one line, exit 2)
    rather than silently replacing the first, e.g. ``--model A --model B``."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        before = getattr(namespace, self.dest, None)
        if before is not None and before != self.default:
            raise argparse.ArgumentError(
                self, f"given twice ({before} and {values}): the command takes one; give it once"
            )
        setattr(namespace, self.dest, values)


def add_command(subparsers: Any, name: str, summary: str) -> argparse.ArgumentParser:
    """The parser of subcommand ``name`` (``summary``: its one-line help and description)."""
    return subparsers.add_parser(
        name,
        help=summary,
        description=textwrap.fill(summary, 80),
        epilog=EPILOG,
        formatter_class=FORMATTER,
        allow_abbrev=False,
    )


def say(message: object, prefix: str = "error") -> None:
    """One line ``fdm-explorer: PREFIX: MESSAGE`` on stderr (whitespace folded)."""
    text = " ".join(str(message).split())
    print(f"fdm-explorer: {prefix}: {text}", file=sys.stderr)


# --------------------------------------------------------------------------- types


# --------------------------------------------------------------------------- options


#: ``--scenario``'s help in a command with ``--model`` (left out: the model's task).
MODEL_TASK_HELP = (
    "scenario name (in fdm_explorer/scenarios) or path to a scenario TOML file "
    "(default: with --model, the task the agent was trained on, read from its "
    "report or run directory; else explorer)"
)


def scenario_options(
    p: argparse.ArgumentParser,
    ex: Scenario,
    *,
    episodes: int,
    dynamics: bool = True,
    boundary_default: str | None = None,
    aircraft_default: str | None = None,
    scenario_help: str | None = None,
) -> None:
    """The scenario options; ``ex`` (the shipped scenario) gives the defaults quoted.
    ``scenario_help``: ``--scenario`` defaults to ``None`` (the command picks the scenario,
    see :func:`apply_model_task`) and says so in this help."""
    from fdm_explorer.envs.explorer import DEFAULT_AIRCRAFT

    taus = ", ".join(f"{ex.episode.level_tau_s[k]:g}" for k in LEVELS)
    if dynamics:
        p.add_argument(
            "--dynamics",
            choices=DYNAMICS,
            default="kinematic",
            action=Given,
            help="dynamics back end: the paper's point mass or JSBSim's F-16 "
            "(default: %(default)s; the --env id's)",
        )
        p.add_argument(
            "--env",
            choices=ENV_IDS,
            default=None,
            metavar="ID",
            help="the registered task id to fly, which sets --dynamics and "
            "--scenario: " + ", ".join(ENV_IDS) + " (default: none)",
        )
    p.add_argument(
        "--scenario",
        default=None if scenario_help else "explorer",
        metavar="NAME_OR_TOML",
        action=Given,
        help=scenario_help
        or "scenario name (in fdm_explorer/scenarios) or path "
        "to a scenario TOML file (default: %(default)s)",
    )
    p.add_argument(
        "--level",
        type=int,
        choices=[int(k) for k in LEVELS],
        default=None,
        help=f"difficulty, sets the operating cycle tau ({ex.name}: {taus} s) "
        f"(default: the scenario's, {ex.episode.level} in {ex.name})",
    )
    p.add_argument(
        "--tau",
        type=tau_seconds,
        default=None,
        metavar="SECONDS",
        help="operating cycle [s]; overrides --level's (default: the level's)",
    )
    p.add_argument(
        "--target",
        choices=TARGET_MODELS,
        default=None,
        help=f"target motion (default: the scenario's, {ex.target.model} in {ex.name})",
    )
    if boundary_default is None:
        p.add_argument(
            "--boundary",
            choices=BOUNDARY_RULES,
            default=None,
            help="map rule: clip (the paper's, kinematic only) or terminate "
            "(leaving the map ends the episode) (default: the scenario's, "
            f"{ex.map.boundary} in {ex.name}; terminate for jsbsim)",
        )
        p.add_argument(
            "--aircraft",
            default=None,
            metavar="NAME_OR_TOML",
            help="aircraft profile name (in aircraft/) or TOML path (default: "
            f"the scenario's, {ex.aircraft} in {ex.name}; "
            f"{DEFAULT_AIRCRAFT['jsbsim']} for jsbsim)",
        )
    else:
        p.add_argument(
            "--boundary",
            choices=BOUNDARY_RULES,
            default=boundary_default,
            help="map rule of both back ends; JSBSim cannot fly clip (default: %(default)s)",
        )
        p.add_argument(
            "--aircraft",
            default=aircraft_default,
            metavar="NAME_OR_TOML",
            help="aircraft profile flown by both back ends, name or TOML path "
            "(default: %(default)s)",
        )
    p.add_argument(
        "--episodes",
        type=int_in(1, MAX_EPISODES),
        default=episodes,
        help=f"episodes per policy, 1 to {MAX_EPISODES:,} (default: %(default)s)",
    )
    p.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=0,
        help=f"seed of the initial states and random policies, 0 to {MAX_SEED} "
        "(default: %(default)s)",
    )


class Given(argparse.Action):
    """A plain option that also records that it was given (``<dest>_given``)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


def apply_env_id(args: argparse.Namespace) -> None:
    """``--env ID``: the id's back end and scenario, unless named; a ``--dynamics`` or a
    ``--scenario`` that contradicts a fixed id is refused in one line (exit 2) naming the
    id that fits (:func:`fdm_explorer.envs.ids.check_task`)."""
    env_id = getattr(args, "env", None)
    if env_id is None:
        return
    from fdm_explorer.config import load_scenario
    from fdm_explorer.envs.ids import TASK_DEFAULTS, check_task

    dynamics, scenario = TASK_DEFAULTS[env_id]
    if not getattr(args, "dynamics_given", False):
        args.dynamics = dynamics
    if not getattr(args, "scenario_given", False):
        args.scenario = scenario
    observation = load_scenario(args.scenario).task.observation
    try:
        check_task(env_id, args.dynamics, observation)
    except ValueError as exc:
        raise ValueError(f"--env {exc}") from None


def apply_model_task(args: argparse.Namespace) -> None:
    """Fill the scenario options left out from the task ``--model`` was trained on
    (:func:`~fdm_explorer.policies.model_files.trained_task`; a note on stderr says so), else the
    shipped scenario. Named options always win; the aircraft is the model's only on the
    back end it was trained on."""
    apply_env_id(args)
    model = getattr(args, "model", None)
    if args.scenario is not None or model is None:
        args.scenario = args.scenario or "explorer"
        return
    from fdm_explorer.policies.model_files import check_model_path, trained_task

    check_model_path(model)  # a wrong path is refused before torch is imported
    found = trained_task(model)
    if found is None:
        args.scenario = "explorer"
        return
    task, where = found
    used = []
    for key, dest in (
        ("scenario", "scenario"),
        ("level", "level"),
        ("target", "target"),
        ("boundary", "boundary"),
        ("cycle_s", "tau"),
        ("aircraft", "aircraft"),
    ):
        if key not in task or getattr(args, dest, None) is not None:
            continue
        if key in ("aircraft", "boundary") and task.get("dynamics") != args.dynamics:
            continue
        setattr(args, dest, task[key])
        used.append(f"{'--tau' if dest == 'tau' else '--' + dest} {task[key]}")
    if used:
        print(
            f"fdm-explorer: {model} flies the task it was trained on ({where}): "
            f"{' '.join(used)} (name any of them to fly another)",
            file=sys.stderr,
        )
    args.scenario = args.scenario or "explorer"


def workers_option(p: argparse.ArgumentParser, what: str | None = None) -> None:
    """``--workers N``: processes flying the episodes (the result does not depend on N)."""
    from fdm_explorer.evaluation.runner import MAX_WORKERS

    p.add_argument(
        "--workers",
        type=int_in(1, MAX_WORKERS),
        default=None,
        metavar="N",
        help=(what or "processes flying the episodes") + "; the same seed gives "
        "the same episodes for any N; 1 flies in this process (default: "
        "every core, at most one per chunk of 8 episodes, for jsbsim; 1 for "
        "kinematic, whose batched core is fast already)",
    )


def per_episode_option(p: argparse.ArgumentParser) -> None:
    """``--per-episode PATH.csv``: one row per episode flown (every policy of the run)."""
    p.add_argument(
        "--per-episode",
        action=Once,
        metavar="PATH.csv",
        default=None,
        help="also write one CSV row per episode: episode index, seed, policy, "
        "termination and every metric of the summary (the folder must "
        "exist; episode i of a seed is the same episode in every run, so "
        "two policies' rows pair up; default: none)",
    )


def ground_options(p: argparse.ArgumentParser, *, replay: bool = False) -> None:
    """The ground-tool options (MAVLink, tlog, signing, offboard, Tacview, pacing)."""
    from fdm_explorer.ground.mavlink.vehicle import DEFAULT_URL

    g = p.add_argument_group("ground tools (MAVLink, Tacview)")
    g.add_argument(
        "--mavlink",
        default=None,
        metavar="URL",
        help="stream the episodes as MAVLink 2 vehicle 1:1 on this pymavlink "
        f"connection string, e.g. {DEFAULT_URL} (QGroundControl's port) "
        "(default: off)",
    )
    g.add_argument(
        "--speed",
        default=None,
        metavar="X",
        help="pace: X times real time, or 'max' for as fast as it goes (default: 1 "
        "with --mavlink, max for --acmi alone)",
    )
    g.add_argument(
        "--tlog",
        default=None,
        metavar="PATH",
        help="record every MAVLink message sent and received in this .tlog "
        "(needs --mavlink; default: none)",
    )
    g.add_argument(
        "--signing-key",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing with the 32-byte key in FILE (64 hex digits): "
        "telemetry signed, unsigned or badly signed input dropped (default: "
        "off)",
    )
    if not replay:
        g.add_argument(
            "--offboard-timeout",
            type=float,
            default=None,
            metavar="SECONDS",
            help="with --offboard: zero acceleration command after this long "
            "(wall clock) without a setpoint (default: 1)",
        )
    g.add_argument(
        "--acmi",
        default=None,
        metavar="PATH",
        help="write the episodes as a Tacview ACMI 2.2 text recording (default: none)",
    )


def command_line(args: argparse.Namespace) -> list[str]:
    """The command as typed (``args.argv`` when ``main`` was given one, else ``sys.argv``),
    for the records a run writes."""
    return ["fdm-explorer", *(sys.argv[1:] if args.argv is None else args.argv)]


def progress_bars(args: argparse.Namespace) -> bool:
    """``--progress`` / ``--no-progress``, else whether stderr is a terminal."""
    return sys.stderr.isatty() if args.progress is None else args.progress
