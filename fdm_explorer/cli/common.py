"""What the ``fdm-explorer`` commands share besides their options: the checks made before
anything flies (the work asked for, output paths, the scenario and a ``--model`` file),
evaluations of the options' scenario and the ground tools of a command.

Every check raises a one-line ``ValueError`` (exit status 2, see :mod:`fdm_explorer.cli`).
The heavy modules (numba-compiled cores, torch, JSBSim, pymavlink) are imported inside the
functions, so that ``--help`` and refusals of bad input stay fast.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fdm_explorer.cli.options import say
from fdm_explorer.config import AircraftProfile, Scenario

#: Most agent steps (episodes x steps per episode) one policy may take on each back end:
#: ~10 min per policy for the batched kinematic model (~1.5 M agent steps/s with a
#: guidance baseline), ~1 h for JSBSim (~600 agent steps/s).
MAX_POLICY_STEPS = {"kinematic": 1_000_000_000, "jsbsim": 2_000_000}
#: compare-dynamics keeps the trajectory of every episode of a policy in memory, ~0.85 kB
#: per agent step and back end: at most this many agent steps per back end (~1.7 GB).
MAX_COMPARE_STEPS = 1_000_000
#: Figure formats ``--figure`` may name (by the file's suffix).
FIGURE_FORMATS = ("png", "pdf", "svg", "eps", "jpg", "jpeg")


def check_work(
    episodes: int,
    scenario: Scenario,
    dynamics: str,
    *,
    limit: int | None = None,
    what: str | None = None,
) -> None:
    """Reject a run of more than ``limit`` agent steps per policy (default: the back end's
    :data:`MAX_POLICY_STEPS`); one line naming ``--episodes``, the episode length and the
    limit."""
    limit = MAX_POLICY_STEPS[dynamics] if limit is None else limit
    ep = scenario.episode
    steps = episodes * ep.max_steps
    if steps > limit:
        raise ValueError(
            f"--episodes {episodes} x {ep.max_steps} steps per episode (duration_s "
            f"{ep.duration_s:g} / tau {ep.cycle_s:g} s) = {steps:,} agent steps per policy, more "
            f"than the {what or dynamics + ' back end'} allows ({limit:,}): use fewer episodes, "
            "a larger --tau or a shorter episode"
        )


def check_output(
    path_text: str, flag: str, *, figure: bool = False, new_folders: bool = True
) -> Path:
    """Check, before the run, that ``path_text`` can be written (its folder created if need
    be; with ``new_folders`` False, a file streamed while the run flies, its folder must
    exist); a figure must end in one of :data:`FIGURE_FORMATS`. One-line ``ValueError`` if
    not. Leaves the file system as it was: the command writes the file (and folders) at the
    end."""
    from fdm_explorer.files import output_kind

    path = Path(path_text)
    try:
        kind = output_kind(path)  # a directory, socket, block device: refused
    except OSError as exc:
        raise ValueError(f"{flag} {path_text!r} {exc.strerror}") from None
    if kind == "stream":  # a FIFO or a device is written through, never opened to check
        if not os.access(path, os.W_OK):
            raise ValueError(f"{flag} {path_text!r} cannot be written (permission denied)")
        return path
    if not new_folders and not path.absolute().parent.exists():
        raise ValueError(
            f"{flag} {path_text!r} cannot be written (no folder "
            f"{str(path.absolute().parent)!r}: create it first)"
        )
    if figure and path.suffix[1:].lower() not in FIGURE_FORMATS:
        raise ValueError(
            f"{flag} {path_text!r}: name a file ending in "
            + ", ".join("." + f for f in FIGURE_FORMATS)
        )
    parents = path.absolute().parents
    folder = next((p for p in parents if p.exists()), None)
    if folder is not None and not folder.is_dir():
        raise ValueError(f"{flag} {path_text!r} cannot be written ({folder} is not a directory)")
    made = [p for p in parents if not p.exists()]  # deepest first
    try:
        for p in reversed(made):
            p.mkdir()
        existed = path.exists()
        with path.open("ab"):
            pass
        if not existed:
            path.unlink()
    except OSError as exc:
        raise ValueError(
            f"{flag} {path_text!r} cannot be written ({exc.strerror or exc})"
        ) from None
    finally:  # leave no trace: the command makes its folders when it writes
        for p in made:
            try:
                p.rmdir()
            except OSError:
                pass
    return path


def check_distinct(outputs: Sequence[tuple[str, str | None]]) -> None:
    """A one-line ``ValueError`` if two of a command's outputs (flag, path or None) name
    the same file (each would overwrite the other; symlinks and hard links included)."""
    from fdm_explorer.files import same_file

    seen: list[tuple[str, str]] = []
    for flag, text in outputs:
        if text is None:
            continue
        first = next((f for f, t in seen if same_file(t, text)), None)
        if first is not None:
            raise ValueError(f"{first} and {flag} name the same file {text!r}: give each its own")
        seen.append((flag, text))


#: The file outputs a command may name (attribute of the parsed options, flag).
OUTPUT_OPTIONS = (
    ("acmi", "--acmi"),
    ("tlog", "--tlog"),
    ("json_out", "--json-out"),
    ("figure", "--figure"),
    ("per_episode", "--per-episode"),
)
#: The files a command may read (attribute, flag); a name without a suffix is looked up
#: where the command would find it (shipped scenarios, profiles, hyper-parameter sets).
INPUT_OPTIONS = (
    ("model", "--model"),
    ("init_model", "--init-model"),
    *((f"model_{k}", f"--model-{k}") for k in "abcd"),
    ("shipped", "--shipped"),
    ("signing_key", "--signing-key"),
    ("config", "--config"),
    ("scenario", "--scenario"),
    ("paper_scenario", "--paper-scenario"),
    ("aircraft", "--aircraft"),
    ("paper_aircraft", "--paper-aircraft"),
    ("twin_aircraft", "--twin-aircraft"),
    ("jsbsim_aircraft", "--jsbsim-aircraft"),
    ("tlog_in", "PATH.tlog (the log replayed)"),
    ("sweep", "SWEEP.toml"),
)
MODEL_FLAGS = ("--model", "--init-model", "--shipped", *(f"--model-{k}" for k in "abcd"))


def _shipped_files(flag: str, name: str) -> list[Path]:
    """The package files a name without a suffix stands for under ``flag``."""
    from fdm_explorer.config.aircraft import aircraft_dirs
    from fdm_explorer.learning.settings import HYPERPARAMS_DIR

    folders = (
        aircraft_dirs()
        if "aircraft" in flag
        else [Path(__file__).resolve().parents[1] / "scenarios"]
        if "scenario" in flag
        else [HYPERPARAMS_DIR]
        if flag == "--config"
        else []
    )
    return [d / f"{name}.toml" for d in folders]


def input_files(args: argparse.Namespace) -> list[tuple[str, Path]]:
    """Every file the options say the command reads (flag, path): the :data:`INPUT_OPTIONS`,
    a model's report beside it (``<stem>.json``) and its run's ``config.toml``."""
    found: list[tuple[str, Path]] = []
    for key, flag in INPUT_OPTIONS:
        values = getattr(args, key, None)
        for value in values if isinstance(values, list) else [values]:
            if not isinstance(value, str):
                continue
            path = Path(value.split("=", 1)[-1] if flag == "--shipped" else value)
            found.append((flag, path))
            if not path.suffix:
                found += [(flag, p) for p in _shipped_files(flag, value)]
            if flag in MODEL_FLAGS:
                found += [
                    (what, p)
                    for what, p in (
                        (f"{flag}'s report", path.with_suffix(".json")),
                        (f"{flag}'s run configuration", path.parent / "config.toml"),
                    )
                    if p.is_file()
                ]
    from fdm_explorer.policies.model_files import agents_dir

    shipped = agents_dir()  # what demo flies without --model, what --shipped names
    found += [
        ("the shipped agents", p)
        for p in sorted(shipped.glob("*"))
        if p.suffix in (".zip", ".json")
    ]
    return found


def protect_inputs(args: argparse.Namespace) -> None:
    """Refuse (one-line ``ValueError``, exit 2) a command whose output (``--acmi``,
    ``--tlog``, ``--json-out``, ``--figure``) names one of its inputs, symlinks and hard
    links included (:func:`fdm_explorer.files.check_inputs_kept`); every command runs it
    before anything is opened for writing."""
    from fdm_explorer.files import check_inputs_kept

    outputs = [(flag, getattr(args, key, None)) for key, flag in OUTPUT_OPTIONS]
    if any(path is not None for _, path in outputs):
        check_inputs_kept(outputs, input_files(args))


def resolve_options(args: argparse.Namespace, dynamics: str) -> tuple[Scenario, AircraftProfile]:
    """Scenario and profile of the options; a JSBSim aircraft is built once to check the
    back end's own requirements (model, FDM rate vs tau) before anything flies."""
    from fdm_explorer.dynamics import make_dynamics
    from fdm_explorer.evaluation.runner import resolve

    sc, prof = resolve(
        dynamics, args.level, args.target, args.tau, args.aircraft, args.scenario, args.boundary
    )
    if dynamics == "jsbsim":
        make_dynamics(dynamics, 1, sc, prof)
    return sc, prof


def load_model(path_text: str) -> Any:
    """The ``--model`` file as a policy named after the file (its stem), checked before
    anything flies."""
    try:
        from fdm_explorer.policies.agents import load_policy
    except ModuleNotFoundError as exc:
        raise ValueError(
            f"--model needs the 'rl' extra ({exc}): pip install 'fdm-explorer[rl]'"
        ) from None
    return load_policy(path_text, name=Path(path_text).stem)


def evaluate_all(
    args: argparse.Namespace, policies: Sequence[str], model: str | None = None
) -> list[dict[str, Any]]:
    """Evaluate the named baselines, then the ``model`` file's agent if given (its
    summary adds ``model``, the path)."""
    sc, _ = resolve_options(args, args.dynamics)
    check_work(args.episodes, sc, args.dynamics)
    per_episode = getattr(args, "per_episode", None)
    if per_episode is not None:
        check_per_episode(args)
    runs: list[tuple[str, str | None]] = [(name, None) for name in policies]
    if model is not None:
        agent = load_model(model)  # checked here, before any worker starts
        runs.append((agent.name, model))
    out = [
        evaluate_one(
            args,
            name,
            path,
            model=path,
            workers=args.workers,
            keep_episodes=per_episode is not None,
        )
        for name, path in runs
    ]
    if per_episode is not None:
        write_per_episode(per_episode, out)
    return out


def check_per_episode(args: argparse.Namespace) -> None:
    """``--per-episode PATH.csv``: a ``.csv`` name in a folder that exists and no other
    output of the command (none of its inputs either: :func:`protect_inputs`, which every
    command runs first); one-line ``ValueError`` else (before anything flies)."""
    text = args.per_episode
    check_output(text, "--per-episode", new_folders=False)
    if Path(text).suffix.lower() != ".csv":
        raise ValueError(f"--per-episode {text!r}: name a .csv file")
    check_distinct([(flag, getattr(args, key, None)) for key, flag in OUTPUT_OPTIONS])


def write_per_episode(path: str, summaries: list[dict[str, Any]]) -> None:
    """Write the ``per_episode`` rows of ``summaries`` (popped from each) to ``path``."""
    from fdm_explorer.evaluation import per_episode

    runs = [
        per_episode.rows(s.pop("per_episode"), seed=s["seed"], policy=s["policy"])
        for s in summaries
    ]
    per_episode.write(path, runs)
    say(
        f"per-episode results of {len(summaries)} "
        f"polic{'y' if len(summaries) == 1 else 'ies'} written to {path}",
        prefix="output",
    )


def evaluate_one(
    args: argparse.Namespace, name: str, model_path: str | None, **how: Any
) -> dict[str, Any]:
    """:func:`~fdm_explorer.evaluation.runner.evaluate` of ``name`` on the options' scenario,
    with ``wall_s`` and ``model`` (the agent's path, if one) added; ``how``: how it flies."""
    from fdm_explorer.evaluation.runner import evaluate

    t0 = time.perf_counter()
    s = evaluate(
        name,
        dynamics=args.dynamics,
        level=args.level,
        target=args.target,
        episodes=args.episodes,
        seed=args.seed,
        scenario=args.scenario,
        aircraft=args.aircraft,
        tau=args.tau,
        boundary=args.boundary,
        **how,
    )
    s["wall_s"] = round(time.perf_counter() - t0, 3)
    if model_path is not None:
        s["model"] = model_path
    return s


def say_live(episodes: int, sc: Scenario, ground: Any) -> None:
    """One line on stderr: how long the streamed episodes take at the pace asked for."""
    if ground.stream is None:
        return
    speed = ground.stream.pacer.speed
    sim_s = episodes * sc.episode.duration_s
    pace = (
        "as fast as it goes"
        if math.isinf(speed)
        else (
            f"at {speed:g}x real time: about {sim_s / speed / 60:.1f} min of wall clock "
            "(--speed X to change it)"
        )
    )
    say(f"{episodes} episodes of {sc.episode.duration_s:g} s simulated, {pace}", prefix="live")


def ground_tools(
    args: argparse.Namespace,
    sc: Scenario | None,
    prof: AircraftProfile | None,
    dynamics: str,
    **more: Any,
) -> Any:
    """The :class:`~fdm_explorer.ground.tools.GroundTools` of the options (paths checked
    first; ``more``: the replay's)."""
    from fdm_explorer.ground.tools import GroundTools

    check_distinct(
        [
            (flag, getattr(args, key, None))
            for flag, key in (
                ("--tlog", "tlog"),
                ("--acmi", "acmi"),
                ("--figure", "figure"),
                ("--json-out", "json_out"),
            )
        ]
    )
    for flag, key in (("--tlog", "tlog"), ("--acmi", "acmi")):
        if getattr(args, key, None) is not None:
            check_output(getattr(args, key), flag, new_folders=False)  # written as it flies
    return GroundTools(
        sc,
        prof,
        dynamics,
        mavlink=args.mavlink,
        tlog=args.tlog,
        signing_key=args.signing_key,
        offboard=getattr(args, "offboard", False),
        offboard_timeout_s=getattr(args, "offboard_timeout", None),
        acmi=args.acmi,
        speed=args.speed,
        on_log=lambda text: say(text, prefix="mavlink"),
        **more,
    )


def experiment_config(args: Any, per_run: tuple[str, ...], why: str, **changes: Any) -> Any:
    """The base training configuration of an experiment (``reproduce``, ``transfer``):
    defaults < ``--config`` < ``--hyperparams`` < ``changes``; a ``--hyperparams`` key the
    experiment sets per run (``per_run``) is refused in one line ending in ``why``."""
    from fdm_explorer.learning.train import config_from, load_config, parse_override

    cfg = load_config(args.config) if args.config else config_from()
    given = dict(parse_override(text) for text in args.hyperparams or [])
    fixed = [k for k in per_run if k in given]
    if fixed:
        raise ValueError(f"--hyperparams {' '.join(fixed)}: {why}")
    given.update({k: v for k, v in changes.items() if v is not None})  # the flags win
    return config_from(cfg, **given)
