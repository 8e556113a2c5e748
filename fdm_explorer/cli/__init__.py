"""The ``fdm-explorer`` command line: ``demo``, ``evaluate``, ``baselines``, ``compare-dynamics``,
``replay``, ``train``, ``plot``, ``reproduce``, ``transfer``.

Every subcommand takes the scenario options (``--scenario``, ``--level``, ``--tau``,
``--target``, ``--boundary``, ``--aircraft``, ``--episodes``, ``--seed``); a value left out
is the scenario's. Flag names mean one thing everywhere: ``--json`` prints JSON to stdout,
``--json-out PATH`` writes it to a file, ``--figure PATH`` names the figure written.

Errors: bad input (an option or configuration value out of range, an unknown name, an
output path that cannot be written, checked before anything flies) ends with one line
``fdm-explorer: error: ...`` on stderr and exit status 2; a failure while running (a
file system or JSBSim error) one line and status 1; Ctrl-C one line and status 130. An
unexpected exception (a bug) prints one line too, with the hint to rerun with
``FDM_EXPLORER_TRACEBACK=1`` set, which shows the full traceback of any error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fdm_explorer import __version__
from fdm_explorer.config import (
    BOUNDARY_RULES,
    DYNAMICS,
    LEVELS,
    TARGET_MODELS,
    AircraftProfile,
    Scenario,
)
from fdm_explorer.reports.tables import flown_in_words, metrics_table

#: The best guidance baseline: ``demo`` flies it beside the shipped agent (alone where no
#: agent ships), ``compare-dynamics`` draws it.
DEMO_POLICY = "pursuit-speed"
#: The guidance baseline ``demo`` flies beside the agent, per back end: the fair
#: one of each back end's task (under clip ``pursuit-bound`` is ``pursuit-speed``).
DEMO_BASELINE = {"kinematic": DEMO_POLICY, "jsbsim": "pursuit-bound"}
#: Most episodes one command flies per policy and back end.
MAX_EPISODES = 100_000
#: Most agent steps (episodes x steps per episode) one policy may take on each back end:
#: ~10 min per policy for the batched kinematic model (~1.5 M agent steps/s with a
#: guidance baseline), ~1 h for JSBSim (~600 agent steps/s).
MAX_POLICY_STEPS = {"kinematic": 1_000_000_000, "jsbsim": 2_000_000}
#: compare-dynamics keeps the trajectory of every episode of a policy in memory, ~0.85 kB
#: per agent step and back end: at most this many agent steps per back end (~1.7 GB).
MAX_COMPARE_STEPS = 1_000_000
#: Seeds accepted by ``--seed`` (unsigned 32 bit).
MAX_SEED = 2**32 - 1
#: Figure formats ``--figure`` may name (by the file's suffix).
FIGURE_FORMATS = ("png", "pdf", "svg", "eps", "jpg", "jpeg")
#: Set to 1 to see the Python traceback of any error.
TRACEBACK_ENV = "FDM_EXPLORER_TRACEBACK"
#: Exit statuses.
EXIT_USAGE, EXIT_FAILURE, EXIT_INTERRUPTED = 2, 1, 130

DESCRIPTION = """\
UCAV moving-target tracking (Chen et al., ICIG 2019, the "Explorer" map) on the paper's
kinematic point mass or JSBSim's F-16 flown by an acceleration autopilot.

Options left out take the scenario's values (the shipped scenario 'explorer': level
{level}, {target} target, map rule '{boundary}'; the jsbsim back end always flies
'terminate'). Run 'fdm-explorer COMMAND --help' for the options of a command."""

EPILOG = f"""\
exit status: 0 done, 2 bad input (one line on stderr), 1 a failure while running,
130 interrupted. Set {TRACEBACK_ENV}=1 to see the Python traceback of an error."""

# --------------------------------------------------------------------------- checks


def int_text(text: str) -> int:
    """An integer written plainly or, as step counts often are, in exponent form (``1e6``,
    ``2.5e5``); ``ValueError`` for anything else (``1.5``, ``1e-3``, ``inf``)."""
    try:
        return int(text)
    except ValueError:
        value = float(text)  # (ValueError for words)
        if not (math.isfinite(value) and value.is_integer()):
            raise ValueError(f"{text!r} is not an integer") from None
        return int(value)


def _int_in(lo: int, hi: int) -> Any:
    """An argparse type: an integer in ``[lo, hi]`` (exponent form allowed: ``1e6``)."""
    def parse(text: str) -> int:
        try:
            value = int_text(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is out of range [{lo}, {hi:,}]")
        return value
    return parse


def _tau(text: str) -> float:
    """An argparse type: an operating cycle > 0 [s] (the scenario checks the upper limit)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} s must be a finite number > 0 (leave "
                                         "--tau out to fly the level's cycle)")
    return value


def check_work(episodes: int, scenario: Scenario, dynamics: str, *,
               limit: int | None = None, what: str | None = None) -> None:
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
            "a larger --tau or a shorter episode")


def check_output(path_text: str, flag: str, *, figure: bool = False) -> Path:
    """Check, before the run, that ``path_text`` can be written (its folder created if need
    be); a figure must end in one of :data:`FIGURE_FORMATS`. One-line ``ValueError`` if not.
    Leaves the file system as it was: the command writes the file (and folders) at the end."""
    path = Path(path_text)
    if path.is_dir():
        raise ValueError(f"{flag} {path_text!r} is a directory: give a file name")
    if figure and path.suffix[1:].lower() not in FIGURE_FORMATS:
        raise ValueError(f"{flag} {path_text!r}: name a file ending in "
                         + ", ".join("." + f for f in FIGURE_FORMATS))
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
        raise ValueError(f"{flag} {path_text!r} cannot be written ({exc.strerror or exc})"
                         ) from None
    finally:  # leave no trace: the command makes its folders when it writes
        for p in made:
            try:
                p.rmdir()
            except OSError:
                pass
    return path


def _resolve(args: argparse.Namespace, dynamics: str) -> tuple[Scenario, AircraftProfile]:
    """Scenario and profile of the options; a JSBSim aircraft is built once to check the
    back end's own requirements (model, FDM rate vs tau) before anything flies."""
    from fdm_explorer.dynamics import make_dynamics
    from fdm_explorer.evaluation.runner import resolve

    sc, prof = resolve(dynamics, args.level, args.target, args.tau, args.aircraft,
                       args.scenario, args.boundary)
    if dynamics == "jsbsim":
        make_dynamics(dynamics, 1, sc, prof)
    return sc, prof


# --------------------------------------------------------------------------- commands


def _load_model(path_text: str) -> Any:
    """The ``--model`` file as a policy named after the file (its stem), checked before
    anything flies."""
    try:
        from fdm_explorer.policies.agents import AgentPolicy, load_agent
    except ModuleNotFoundError as exc:
        raise ValueError(f"--model needs the 'rl' extra ({exc}): pip install "
                         "'fdm-explorer[rl]'") from None
    return AgentPolicy(load_agent(path_text), name=Path(path_text).stem)


def _evaluate_all(args: argparse.Namespace, policies: Sequence[str],
                  model: str | None = None) -> list[dict[str, Any]]:
    """Evaluate the named baselines, then the ``model`` file's agent if given (its
    summary adds ``model``, the path)."""
    sc, _ = _resolve(args, args.dynamics)
    check_work(args.episodes, sc, args.dynamics)
    runs: list[tuple[str, str | None]] = [(name, None) for name in policies]
    if model is not None:
        agent = _load_model(model)  # checked here, before any worker starts
        runs.append((agent.name, model))
    return [_evaluate_one(args, name, path, model=path, workers=args.workers)
            for name, path in runs]


def _evaluate_one(args: argparse.Namespace, name: str, model_path: str | None,
                  **how: Any) -> dict[str, Any]:
    """:func:`~fdm_explorer.evaluation.runner.evaluate` of ``name`` on the options' scenario, with
    ``wall_s`` and ``model`` (the agent's path, if one) added; ``how``: how it flies."""
    from fdm_explorer.evaluation.runner import evaluate

    t0 = time.perf_counter()
    s = evaluate(name, dynamics=args.dynamics, level=args.level, target=args.target,
                 episodes=args.episodes, seed=args.seed, scenario=args.scenario,
                 aircraft=args.aircraft, tau=args.tau, boundary=args.boundary, **how)
    s["wall_s"] = round(time.perf_counter() - t0, 3)
    if model_path is not None:
        s["model"] = model_path
    return s


def _cmd_evaluate(args: argparse.Namespace) -> int:
    _apply_model_task(args)
    if args.mavlink is None and args.acmi is None and not args.offboard:
        if (args.tlog, args.signing_key, args.speed, args.offboard_timeout) != (None,) * 4:
            _ground_tools(args, *_resolve(args, args.dynamics), args.dynamics)  # says why
        (s,) = _evaluate_all(args, [args.policy] if args.policy else [], args.model)
    else:
        s = _evaluate_live(args)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['policy']}: {flown_in_words(s)}; {s['episodes']} episodes in {s['wall_s']} s")
    print(metrics_table([s]))
    print("terminations:", s["terminations"])
    return 0


def _evaluate_live(args: argparse.Namespace) -> dict[str, Any]:
    """``evaluate`` with ground tools: the episodes flown one at a time in this process,
    streamed."""
    sc, prof = _resolve(args, args.dynamics)
    check_work(args.episodes, sc, args.dynamics)
    if args.workers not in (None, 1):
        raise ValueError(f"--workers {args.workers}: a live run (--mavlink, --acmi) flies in "
                         "this process: leave --workers out")
    agent = _load_model(args.model) if args.model is not None else None
    with _ground_tools(args, sc, prof, args.dynamics) as ground:
        if args.offboard:
            name, policy, model = "offboard", ground.policy(), None
        elif agent is not None:
            name, policy, model = agent.name, agent, args.model
        else:
            name, policy, model = args.policy, None, None
        ground.set_what(f"{name} on {args.dynamics}")
        _say_live(args.episodes, sc, ground)
        s = _evaluate_one(args, name, model, policy=policy, stream=ground.stream)
        for line in ground.summary():
            _say(line, prefix="ground")
    return s


def _cmd_replay(args: argparse.Namespace) -> int:
    from fdm_explorer.ground.mavlink.replay import load_recording, replay
    from fdm_explorer.ground.tools import GroundTools

    if args.mavlink is None and args.acmi is None:
        raise ValueError("replay needs --mavlink URL (stream it) or --acmi PATH (write it "
                         "for Tacview), or both")
    GroundTools.check_flags(args.mavlink, args.tlog, args.signing_key)  # before the log
    for flag, key in (("--tlog", "tlog"), ("--acmi", "acmi")):
        out = getattr(args, key)
        if out is not None and Path(out).resolve() == Path(args.tlog_in).resolve():
            raise ValueError(f"{flag} {out!r} is the log being replayed")
    rec = load_recording(args.tlog_in)
    with _ground_tools(args, None, None, "replay", replay_of=rec,
                       title=f"fdm-explorer replay of {Path(args.tlog_in).name}") as ground:
        done = replay(rec, vehicle=ground.vehicle, acmi=ground.acmi, speed=ground.pace)
    print(f"replayed {args.tlog_in}: {done['episodes']} episodes, {done['sim_s']:.1f} s "
          f"recorded in {done['wall_s']:.1f} s")
    for line in ground.summary():
        print(line)
    return 0


def _cmd_baselines(args: argparse.Namespace) -> int:
    from fdm_explorer.policies.baselines import BASELINES

    _apply_model_task(args)
    out = _evaluate_all(args, BASELINES, args.model)
    if args.json:
        print(json.dumps(out))
        return 0
    agent = f" and {args.model}" if args.model else ""
    print(f"baselines{agent}: {flown_in_words(out[0])}; {args.episodes} episodes each")
    print(metrics_table(out, markdown=args.markdown))
    return 0


#: The scenario ``demo`` flies on each back end unless ``--scenario`` says otherwise: the
#: task its shipped agent was trained on (the F-16's: explorer-f16's observation and map).
DEMO_SCENARIO = {"kinematic": "explorer", "jsbsim": "explorer-f16"}


def _demo_agent(args: argparse.Namespace, level: int) -> Path | None:
    """The agent ``demo`` flies: ``--model``, else the shipped one of this back end and
    level (None when none ships)."""
    from fdm_explorer.policies.agents import shipped_agent_path

    if args.model is not None:
        return Path(args.model)
    try:
        return shipped_agent_path(args.dynamics, level)
    except ValueError:
        return None


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.scenario is None:
        args.scenario = DEMO_SCENARIO[args.dynamics]

    sc, prof = _resolve(args, args.dynamics)
    check_work(args.episodes, sc, args.dynamics)
    figure = check_output(args.figure, "--figure", figure=True)
    agent_path = None if args.offboard else _demo_agent(args, sc.episode.level)
    agent = None
    if agent_path is not None:  # loaded (and checked) before any link opens
        from fdm_explorer.policies.agents import AgentPolicy, load_agent

        agent = AgentPolicy(load_agent(agent_path))
    with _ground_tools(args, sc, prof, args.dynamics) as ground:
        return _demo(args, sc, prof, figure, ground, agent_path, agent)


def _demo(args: argparse.Namespace, sc: Scenario, prof: AircraftProfile, figure: Path,
          ground: Any, agent_path: Path | None, agent: Any) -> int:
    from fdm_explorer.evaluation.side_by_side import fly_side_by_side
    from fdm_explorer.policies.baselines import make_baseline

    flown: list[tuple[str, Any]] = []
    if args.offboard:
        flown.append(("offboard", ground.policy()))
    elif agent_path is not None:
        flown.append((agent_path.stem, agent))
    baseline = DEMO_BASELINE[args.dynamics]
    if not args.offboard:
        flown.append((baseline, make_baseline(baseline, sc, prof, seed=args.seed)))
    live = ground.stream is not None
    ground.set_what(f"{flown[0][0]} on {args.dynamics}")
    t0 = time.perf_counter()
    if live:
        _say_live(args.episodes, sc, ground)
    results = fly_side_by_side(flown, sc, prof, args.dynamics, args.episodes, args.seed,
                               stream=ground.stream)
    summaries = [s for s, _ in results]
    firsts = [(f"UCAV ({name})", traj) for (name, _), (_, traj) in
              zip(flown, results, strict=True)]
    what = (f"trained agent {agent_path} beside the best guidance baseline, {baseline}"
            if agent_path is not None else
            "the acceleration setpoints of a MAVLink peer (offboard)" if args.offboard else
            f"policy {baseline} (no trained agent ships for the {args.dynamics} back end "
            f"at level {sc.episode.level})")
    if live:
        what += f"; {flown[0][0]} streamed"
    print(f"fdm-explorer demo: {what}; {flown_in_words(summaries[0])}; {args.episodes} episodes "
          f"each in {time.perf_counter() - t0:.1f} s")
    print(metrics_table(summaries))
    for s in summaries:
        print(f"terminations ({s['policy']}):", s["terminations"])
    from fdm_explorer.reports.plots import plot_trajectories

    caught = ", ".join(f"{name}: {tr.metrics['captured']}" for name, tr in
                       zip((n for n, _ in flown), (t for _, t in firsts), strict=True))
    path = plot_trajectories(firsts, sc.map, figure,
                             title=f"{sc.name}, level {sc.episode.level}, episode 0 "
                                   f"(captured - {caught})",
                             capture_distance_m=sc.episode.capture_distance_m)
    print(f"trajectory figure: {path}")
    for line in ground.summary():
        print(line)
    return 0


def _compare_command(args: argparse.Namespace, sc: Scenario) -> str:
    """The command line that reproduces this comparison (every value spelt out)."""
    parts = ["fdm-explorer", "compare-dynamics", "--policies", *args.policies,
             "--scenario", args.scenario, "--level", str(sc.episode.level),
             "--target", sc.target.model, "--boundary", sc.map.boundary,
             "--aircraft", args.aircraft, "--episodes", str(args.episodes),
             "--seed", str(args.seed)]
    if args.tau is not None:
        parts += ["--tau", f"{args.tau:g}"]
    return shlex.join(parts)


def _cmd_compare(args: argparse.Namespace) -> int:
    from fdm_explorer.evaluation.compare import BACKENDS, compare_dynamics, comparison_table, setups

    if len(set(args.policies)) != len(args.policies):
        raise ValueError(f"--policies {' '.join(args.policies)}: each policy once")
    figure_policy = args.figure_policy
    if figure_policy is None:
        figure_policy = DEMO_POLICY if DEMO_POLICY in args.policies else args.policies[-1]
    elif figure_policy not in args.policies:
        raise ValueError(f"--figure-policy {figure_policy} is not among --policies "
                         f"({' '.join(args.policies)})")
    runs = setups(scenario=args.scenario, level=args.level, target=args.target, tau=args.tau,
                  aircraft=args.aircraft, boundary=args.boundary)
    sc = runs["kinematic"][0]
    check_work(args.episodes, sc, "jsbsim", what="compare-dynamics (every trajectory kept)",
               limit=min(MAX_COMPARE_STEPS, MAX_POLICY_STEPS["jsbsim"]))
    figure = check_output(args.figure, "--figure", figure=True)
    json_out = None if args.json_out is None else check_output(args.json_out, "--json-out")
    if json_out is not None and json_out.resolve() == figure.resolve():
        raise ValueError(f"--figure and --json-out name the same file {args.figure!r}")
    command = _compare_command(args, sc)
    t0 = time.perf_counter()
    res = compare_dynamics(args.policies, scenario=args.scenario, level=args.level,
                           target=args.target, tau=args.tau, episodes=args.episodes,
                           seed=args.seed, aircraft=args.aircraft, boundary=args.boundary,
                           workers=args.workers)
    wall = time.perf_counter() - t0
    from fdm_explorer.reports.plots import plot_trajectories

    ex = res["policies"][figure_policy]["example"]
    fig = plot_trajectories([(f"{dyn} ({figure_policy})", ex[dyn]) for dyn in BACKENDS],
                            sc.map, figure,
                            title=f"same policy, same start: kinematic vs JSBSim F-16 "
                                  f"({sc.name}, level {sc.episode.level}, episode 0)",
                            capture_distance_m=sc.episode.capture_distance_m)
    for per in res["policies"].values():
        per.pop("example")
    res["command"] = command
    res["wall_s"] = round(wall, 1)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(res, indent=1) + "\n")
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"{command}  ({wall:.0f} s)")
    print(comparison_table(res))
    print(f"trajectory figure: {fig}")
    if json_out is not None:
        print(f"results: {json_out}")
    return 0


#: ``train`` options that map onto a training setting (flag dest -> TrainConfig name).
TRAIN_FLAGS = {"dynamics": "dynamics", "level": "level", "target": "target",
               "scenario": "scenario", "boundary": "boundary", "aircraft": "aircraft",
               "tau": "cycle_s", "seed": "seed", "steps": "steps", "n_envs": "n_envs",
               "eval_every": "eval_every", "eval_episodes": "eval_episodes",
               "checkpoint_every": "checkpoint_every", "stop_tracking": "stop_tracking",
               "workers": "workers", "init_model": "init_model", "select_on": "select_on"}


def _train_config(args: argparse.Namespace) -> Any:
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


def _cmd_train(args: argparse.Namespace) -> int:
    from fdm_explorer.learning import train as training

    progress = sys.stderr.isatty() if args.progress is None else args.progress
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
        cfg = _train_config(args)
        run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(cfg)
    try:
        if args.resume is not None:
            result = training.resume(run_dir, steps=args.steps, progress=progress)
        else:
            command = ["fdm-explorer", *(sys.argv[1:] if args.argv is None else args.argv)]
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


def _cmd_plot(args: argparse.Namespace) -> int:
    from fdm_explorer.reports.figures import plot_run

    t0 = time.perf_counter()
    paths = plot_run(args.run_dir, args.out_dir, episodes=args.episodes, seed=args.seed)
    print(f"figures of {args.run_dir} ({time.perf_counter() - t0:.1f} s):")
    for path in paths:
        print(f"  {path}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from fdm_explorer.evaluation.runner import resolve
    from fdm_explorer.experiments import reproduce as rep
    from fdm_explorer.learning.train import config_from, load_config, parse_override

    cfg = load_config(args.config) if args.config else config_from()
    changes = dict(parse_override(text) for text in args.hyperparams or [])
    fixed = [k for k in rep.PER_RUN_SETTINGS if k in changes]
    if fixed:
        raise ValueError(f"--hyperparams {' '.join(fixed)}: reproduce sets level, seed and steps "
                         "per run (--levels, --seeds, --steps) and flies each level's cycle")
    if args.target is not None:
        changes["target"] = args.target
    cfg = config_from(cfg, **changes)
    plan = rep.make_plan(cfg, levels=args.levels, seeds=args.seeds, steps=args.steps,
                         paper_scale=args.paper_scale, episodes=args.episodes,
                         test_seed=args.test_seed, jobs=args.jobs)
    for level in plan.levels:
        sc, _ = resolve(cfg.dynamics, level, cfg.target, None, cfg.aircraft, cfg.scenario,
                        cfg.boundary)
        check_work(plan.episodes, sc, cfg.dynamics)
    out = rep.check_out_dir(args.out_dir) if args.out_dir else rep.default_out_dir()
    check_output(str(out / "report.md"), "--out-dir")
    _say(f"{rep.describe(plan)}; writing {out}", prefix="reproduce")
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    command = ["fdm-explorer", *(sys.argv[1:] if args.argv is None else args.argv)]
    res = rep.reproduce(plan, out, progress=progress, command=command,
                        log=lambda line: _say(line, prefix="reproduce"))
    for e in res["levels"]:
        track, cap = (rep.fmt("rate", e["sac"][k]["mean"]) for k in ("tracking_success_rate",
                                                                     "capture_rate"))
        print(f"level {e['level']}: SAC tracking success {track}, capture {cap} (mean of "
              f"{len(e['runs'])} seeds)")
    print(f"report: {out / 'report.md'} (results.json beside it; {res['wall_s']:.0f} s)")
    return 0


def _labelled(items: list[str]) -> dict[str, str]:
    """``LABEL=PATH`` or ``PATH`` (labelled by its file name) -> {label: path}."""
    out: dict[str, str] = {}
    for item in items:
        label, sep, path = item.partition("=")
        label, path = (label, path) if sep and not label.endswith((".zip", "/")) else (
            Path(item).stem, item)
        if label in out:
            raise ValueError(f"--shipped {item!r}: the label {label!r} is given twice")
        out[label] = path
    return out


def _cmd_transfer(args: argparse.Namespace) -> int:
    from fdm_explorer.experiments import transfer as tr
    from fdm_explorer.experiments.reproduce import check_out_dir, fmt
    from fdm_explorer.learning.train import config_from, load_config, parse_override

    cfg = load_config(args.config) if args.config else config_from()
    changes = dict(parse_override(text) for text in args.hyperparams or [])
    fixed = [k for k in tr.PER_ARM_SETTINGS if k in changes]
    if fixed:
        raise ValueError(f"--hyperparams {' '.join(fixed)}: the study sets these per arm "
                         "(--steps-<arm>, --model-<arm>, the scenario and aircraft options)")
    cfg = config_from(cfg, **changes)
    keys = ("a", "b", "c", "d")
    steps = {k: getattr(args, f"steps_{k}") for k in keys if getattr(args, f"steps_{k}")}
    models = {k: getattr(args, f"model_{k}") for k in keys if getattr(args, f"model_{k}")}
    arms = tr.default_arms(steps, paper_scenario=args.paper_scenario,
                           paper_aircraft=args.paper_aircraft, f16_scenario=args.f16_scenario,
                           twin_aircraft=args.twin_aircraft,
                           jsbsim_aircraft=args.jsbsim_aircraft)
    backends = tr.default_backends(twin_aircraft=args.twin_aircraft,
                                   jsbsim_aircraft=args.jsbsim_aircraft)
    study = tr.make_study(cfg, arms=arms, backends=backends, models=models,
                          episodes=args.episodes, test_seed=args.test_seed, workers=args.workers,
                          baselines=args.baselines, baseline_scenario=args.f16_scenario,
                          shipped=_labelled(args.shipped or []),
                          shipped_episodes=args.shipped_episodes)
    out = check_out_dir(args.out_dir) if args.out_dir else tr.default_out_dir()
    check_output(str(out / "report.md"), "--out-dir")
    trained = [a for a in study.arms if a.key not in study.models]
    _say(f"{len(trained)} arm(s) to train ({', '.join(f'{a.key} {a.steps:,}' for a in trained)}"
         f" env steps), {len(study.arms)} agents x {len(study.backends)} back ends x "
         f"{study.episodes:,} test episodes; writing {out}", prefix="transfer")
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    command = ["fdm-explorer", *(sys.argv[1:] if args.argv is None else args.argv)]
    res = tr.transfer(study, out, progress=progress, command=command,
                      log=lambda line: _say(line, prefix="transfer"))
    for a in res["arms"]:
        print(f"arm {a['key']} ({a['label']}): " + ", ".join(
            f"{e['backend']} {fmt('rate', e['tracking_success_rate'])}"
            for e in a["evaluations"]) + " tracking success")
    for a in res.get("shipped", []):
        print(f"{a['label']}: " + ", ".join(
            f"{e['backend']} {fmt('rate', e['tracking_success_rate'])}"
            for e in a["evaluations"]) + f" tracking success ({study.shipped_episodes:,} "
            "episodes)")
    print(f"report: {out / 'report.md'} (results.json, transfer.png beside it; "
          f"{res['wall_s']:.0f} s)")
    return 0


# --------------------------------------------------------------------------- parser


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block)."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _model_task_default(p: argparse.ArgumentParser) -> None:
    """``--scenario`` of a command with ``--model``: the task the model was trained on."""
    for action in p._actions:
        if action.dest == "scenario":
            action.default = None
            action.help = ("scenario name (in fdm_explorer/scenarios) or path to a scenario "
                           "TOML file (default: with --model, the task the agent was trained "
                           "on, read from its report or run directory; else explorer)")


def _apply_model_task(args: argparse.Namespace) -> None:
    """Fill the scenario options left out from the task ``--model`` was trained on
    (:func:`~fdm_explorer.policies.agents.trained_task`; a note on stderr says so), else the
    shipped scenario. Named options always win; the aircraft is the model's only on the
    back end it was trained on."""
    model = getattr(args, "model", None)
    if args.scenario is not None or model is None:
        args.scenario = args.scenario or "explorer"
        return
    from fdm_explorer.policies.agents import trained_task

    found = trained_task(model)
    if found is None:
        args.scenario = "explorer"
        return
    task, where = found
    used = []
    for key, dest in (("scenario", "scenario"), ("level", "level"), ("target", "target"),
                      ("boundary", "boundary"), ("cycle_s", "tau"), ("aircraft", "aircraft")):
        if key not in task or getattr(args, dest, None) is not None:
            continue
        if key in ("aircraft", "boundary") and task.get("dynamics") != args.dynamics:
            continue
        setattr(args, dest, task[key])
        used.append(f"{'--tau' if dest == 'tau' else '--' + dest} {task[key]}")
    if used:
        print(f"fdm-explorer: {model} flies the task it was trained on ({where}): "
              f"{' '.join(used)} (name any of them to fly another)", file=sys.stderr)
    args.scenario = args.scenario or "explorer"


def _scenario_options(p: argparse.ArgumentParser, ex: Scenario, *, episodes: int,
                      dynamics: bool = True, boundary_default: str | None = None,
                      aircraft_default: str | None = None) -> None:
    """The scenario options; ``ex`` (the shipped scenario) gives the defaults quoted."""
    from fdm_explorer.envs.explorer import DEFAULT_AIRCRAFT

    taus = ", ".join(f"{ex.episode.level_tau_s[k]:g}" for k in LEVELS)
    if dynamics:
        p.add_argument("--dynamics", choices=DYNAMICS, default="kinematic",
                       help="dynamics back end: the paper's point mass or JSBSim's F-16 "
                            "(default: %(default)s)")
    p.add_argument("--scenario", default="explorer", metavar="NAME_OR_TOML",
                   help="scenario name (in fdm_explorer/scenarios) or path to a scenario "
                        "TOML file (default: %(default)s)")
    p.add_argument("--level", type=int, choices=[int(k) for k in LEVELS], default=None,
                   help=f"difficulty, sets the operating cycle tau ({ex.name}: {taus} s) "
                        f"(default: the scenario's, {ex.episode.level} in {ex.name})")
    p.add_argument("--tau", type=_tau, default=None, metavar="SECONDS",
                   help="operating cycle [s]; overrides --level's (default: the level's)")
    p.add_argument("--target", choices=TARGET_MODELS, default=None,
                   help=f"target motion (default: the scenario's, {ex.target.model} in "
                        f"{ex.name})")
    if boundary_default is None:
        p.add_argument("--boundary", choices=BOUNDARY_RULES, default=None,
                       help="map rule: clip (the paper's, kinematic only) or terminate "
                            "(leaving the map ends the episode) (default: the scenario's, "
                            f"{ex.map.boundary} in {ex.name}; terminate for jsbsim)")
        p.add_argument("--aircraft", default=None, metavar="NAME_OR_TOML",
                       help="aircraft profile name (in aircraft/) or TOML path (default: "
                            f"the scenario's, {ex.aircraft} in {ex.name}; "
                            f"{DEFAULT_AIRCRAFT['jsbsim']} for jsbsim)")
    else:
        p.add_argument("--boundary", choices=BOUNDARY_RULES, default=boundary_default,
                       help="map rule of both back ends; JSBSim cannot fly clip "
                            "(default: %(default)s)")
        p.add_argument("--aircraft", default=aircraft_default, metavar="NAME_OR_TOML",
                       help="aircraft profile flown by both back ends, name or TOML path "
                            "(default: %(default)s)")
    p.add_argument("--episodes", type=_int_in(1, MAX_EPISODES), default=episodes,
                   help=f"episodes per policy, 1 to {MAX_EPISODES:,} (default: %(default)s)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=0,
                   help=f"seed of the initial states and random policies, 0 to {MAX_SEED} "
                        "(default: %(default)s)")


def _workers_option(p: argparse.ArgumentParser, what: str | None = None) -> None:
    """``--workers N``: processes flying the episodes (the result does not depend on N)."""
    from fdm_explorer.evaluation.runner import MAX_WORKERS

    p.add_argument("--workers", type=_int_in(1, MAX_WORKERS), default=None, metavar="N",
                   help=(what or "processes flying the episodes") + "; the same seed gives "
                        "the same episodes for any N; 1 flies in this process (default: "
                        "every core, at most one per chunk of 8 episodes, for jsbsim; 1 for "
                        "kinematic, whose batched core is fast already)")


def _ground_options(p: argparse.ArgumentParser, *, replay: bool = False) -> None:
    """The ground-tool options (MAVLink, tlog, signing, offboard, Tacview, pacing)."""
    from fdm_explorer.ground.mavlink.vehicle import DEFAULT_URL

    g = p.add_argument_group("ground tools (MAVLink, Tacview)")
    g.add_argument("--mavlink", default=None, metavar="URL",
                   help="stream the episodes as MAVLink 2 vehicle 1:1 on this pymavlink "
                        f"connection string, e.g. {DEFAULT_URL} (QGroundControl's port) "
                        "(default: off)")
    g.add_argument("--speed", default=None, metavar="X",
                   help="pace: X times real time, or 'max' for as fast as it goes (default: 1 "
                        "with --mavlink, max for --acmi alone)")
    g.add_argument("--tlog", default=None, metavar="PATH",
                   help="record every MAVLink message sent and received in this .tlog "
                        "(needs --mavlink; default: none)")
    g.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing with the 32-byte key in FILE (64 hex digits): "
                        "telemetry signed, unsigned or badly signed input dropped (default: "
                        "off)")
    if not replay:
        g.add_argument("--offboard-timeout", type=float, default=None, metavar="SECONDS",
                       help="with --offboard: zero acceleration command after this long "
                            "(simulated time) without a setpoint (default: 1)")
    g.add_argument("--acmi", default=None, metavar="PATH",
                   help="write the episodes as a Tacview ACMI 2.2 text recording "
                        "(default: none)")


def _say_live(episodes: int, sc: Scenario, ground: Any) -> None:
    """One line on stderr: how long the streamed episodes take at the pace asked for."""
    import math

    if ground.stream is None:
        return
    speed = ground.stream.pacer.speed
    sim_s = episodes * sc.episode.duration_s
    pace = "as fast as it goes" if math.isinf(speed) else (
        f"at {speed:g}x real time: about {sim_s / speed / 60:.1f} min of wall clock "
        "(--speed X to change it)")
    _say(f"{episodes} episodes of {sc.episode.duration_s:g} s simulated, {pace}",
         prefix="live")


def _ground_tools(args: argparse.Namespace, sc: Scenario | None,
                  prof: AircraftProfile | None, dynamics: str, **more: Any) -> Any:
    """The :class:`~fdm_explorer.ground.tools.GroundTools` of the options (paths checked first;
    ``more``: the replay's)."""
    from fdm_explorer.ground.tools import GroundTools

    for flag, key in (("--tlog", "tlog"), ("--acmi", "acmi")):
        if getattr(args, key, None) is not None:
            check_output(getattr(args, key), flag)
    return GroundTools(sc, prof, dynamics, mavlink=args.mavlink, tlog=args.tlog,
                       signing_key=args.signing_key, offboard=getattr(args, "offboard", False),
                       offboard_timeout_s=getattr(args, "offboard_timeout", None),
                       acmi=args.acmi, speed=args.speed,
                       on_log=lambda text: _say(text, prefix="mavlink"), **more)


def build_parser() -> argparse.ArgumentParser:
    """The ``fdm-explorer`` argument parser."""
    from fdm_explorer.config import load_scenario
    from fdm_explorer.policies.baselines import BASELINES, COMPARE_POLICIES

    ex = load_scenario("explorer")
    fmt = argparse.RawDescriptionHelpFormatter
    description = "\n\n".join(
        textwrap.fill(" ".join(par.split()), 88) for par in DESCRIPTION.format(
            level=ex.episode.level, target=ex.target.model, boundary=ex.map.boundary
        ).split("\n\n"))
    parser = _Parser(prog="fdm-explorer", description=description, epilog=EPILOG,
                     formatter_class=fmt, allow_abbrev=False)
    parser.add_argument("--version", action="version", version=f"fdm-explorer {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, summary: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=summary, description=textwrap.fill(summary, 80),
                              epilog=EPILOG,
                              formatter_class=fmt, allow_abbrev=False)

    p = add("demo", "fly the shipped SAC agent of the level beside the best guidance "
                    "baseline (" + ", ".join(f"{v} on {k}" for k, v in DEMO_BASELINE.items())
                    + ") on the same episodes, print their metrics and draw episode 0")
    _scenario_options(p, ex, episodes=20)
    for action in p._actions:  # demo: each back end's own task by default
        if action.dest == "scenario":
            action.default = None
            action.help = ("scenario name (in fdm_explorer/scenarios) or path to a scenario "
                           "TOML file (default: " + ", ".join(
                               f"{v} for {k}" for k, v in DEMO_SCENARIO.items())
                           + ": the task each back end's shipped agent learned)")
    p.add_argument("--model", default=None, metavar="PATH",
                   help="SB3 SAC zip to fly instead (default: data/agents/sac-<dynamics>-"
                        "level<L>.zip; the baseline alone when none ships)")
    p.add_argument("--figure", default="out/demo_trajectory.png", metavar="PATH",
                   help="trajectory figure to write, " + "/".join(FIGURE_FORMATS)
                        + " (default: %(default)s)")
    p.add_argument("--offboard", action="store_true",
                   help="fly the acceleration setpoints of a MAVLink peer "
                        "(SET_POSITION_TARGET_LOCAL_NED) instead of a policy (needs --mavlink; "
                        "default: off)")
    _ground_options(p)
    p.set_defaults(func=_cmd_demo)

    p = add("evaluate", "evaluate one guidance policy or a trained agent over many episodes")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy", choices=BASELINES,
                     help="the guidance policy to fly (no default: give --policy, --model or "
                          "--offboard)")
    who.add_argument("--model", metavar="PATH",
                     help="a trained SAC agent to fly instead, a model .zip (SAC.save) such as "
                          "RUN_DIR/best_model.zip (no default)")
    who.add_argument("--offboard", action="store_true",
                     help="fly the acceleration setpoints of a MAVLink peer instead (needs "
                          "--mavlink; no default: give --policy, --model or --offboard)")
    _scenario_options(p, ex, episodes=100)
    _model_task_default(p)
    _workers_option(p)
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the table (default: off)")
    _ground_options(p)
    p.set_defaults(func=_cmd_evaluate)

    p = add("baselines", "evaluate every guidance policy, side by side")
    _scenario_options(p, ex, episodes=1000)
    _model_task_default(p)
    _workers_option(p)
    p.add_argument("--model", metavar="PATH", default=None,
                   help="also fly this trained SAC agent (model .zip) on the same episodes, "
                        "in the last column (default: none)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--markdown", action="store_true",
                     help="print the table as Markdown (default: off)")
    out.add_argument("--json", action="store_true",
                     help="print a JSON list, one object per policy (default: off)")
    p.set_defaults(func=_cmd_baselines)

    p = add("compare-dynamics", "the same policies and initial states through the kinematic "
                                "model and JSBSim's F-16, side by side")
    p.add_argument("--policies", nargs="+", choices=BASELINES, default=list(COMPARE_POLICIES),
                   metavar="POLICY",
                   help=f"policies to fly, each once: {', '.join(BASELINES)} "
                        f"(default: {' '.join(COMPARE_POLICIES)})")
    _scenario_options(p, ex, episodes=200, dynamics=False, boundary_default="terminate",
                      aircraft_default="f16")
    _workers_option(p, what="processes flying the JSBSim episodes (the kinematic ones fly "
                            "in this process)")
    p.add_argument("--figure", default="out/compare_dynamics.png", metavar="PATH",
                   help="figure of one episode through both back ends, "
                        + "/".join(FIGURE_FORMATS) + " (default: %(default)s)")
    p.add_argument("--figure-policy", default=None, choices=BASELINES, metavar="POLICY",
                   help=f"whose episode 0 the figure shows, one of --policies (default: "
                        f"{DEMO_POLICY} if flown, else the last of --policies)")
    p.add_argument("--json", action="store_true",
                   help="print the results as one JSON object instead of the tables "
                        "(default: off)")
    p.add_argument("--json-out", default=None, metavar="PATH",
                   help="also write the results to this JSON file (default: none)")
    p.set_defaults(func=_cmd_compare)

    from fdm_explorer.reports.figures import FIGURES, MAX_PLOT_EPISODES

    p = add("plot", "draw the figures of a training run directory as PNG: "
                    + ", ".join(FIGURES))
    p.add_argument("run_dir", metavar="RUN_DIR", help="what fdm-explorer train wrote")
    p.add_argument("--out-dir", default=None, metavar="DIR",
                   help="folder of the figures (default: RUN_DIR/figures)")
    p.add_argument("--episodes", type=_int_in(1, MAX_PLOT_EPISODES), default=3,
                   help="evaluation episodes the run's model flies for the trajectory "
                        f"figure, 1 to {MAX_PLOT_EPISODES} (default: %(default)s)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=0,
                   help="seed of those (held-out) episodes (default: %(default)s)")
    p.set_defaults(func=_cmd_plot)

    p = add("replay", "stream a recorded .tlog again as a MAVLink vehicle (QGroundControl, "
                      "MAVProxy), and/or turn it into a Tacview recording")
    p.add_argument("tlog_in", metavar="PATH.tlog",
                   help="the log to replay (what --tlog wrote, or a ground station's)")
    _ground_options(p, replay=True)
    p.set_defaults(func=_cmd_replay)

    _train_parser(add("train", "train a Soft Actor-Critic agent (stable-baselines3): "
                               "checkpoints, held-out evaluation, TensorBoard"), ex)
    _reproduce_parser(add("reproduce", "the paper's experiment: SAC at each difficulty level "
                                       "over several seeds against the random policy and the "
                                       "guidance baselines; one Markdown report"), ex)
    _transfer_parser(add("transfer", "the transfer study at level 3, each scenario's own "
                                     "target: SAC trained on the paper's kinematic model, "
                                     "on the F-16's kinematic twin, on JSBSim, and the "
                                     "twin's agent fine-tuned on JSBSim, each flown on the "
                                     "twin and on JSBSim; one Markdown report"))
    return parser


def _transfer_parser(p: argparse.ArgumentParser) -> None:
    from fdm_explorer.experiments import reproduce as rep
    from fdm_explorer.experiments import transfer as tr

    arms = {a.key: a for a in tr.default_arms()}
    for key, arm in arms.items():
        p.add_argument(f"--steps-{key}", type=_int_in(1, 10**9), default=None, metavar="STEPS",
                       help=f"environment steps of arm {key}, {arm.label} (default: "
                            f"{arm.steps:,})")
    for key in arms:
        p.add_argument(f"--model-{key}", default=None, metavar="PATH",
                       help=f"reuse this SAC model .zip as arm {key}'s agent instead of "
                            "training it (its cost from the run.json beside it)"
                            + (f"; arm {[a.key for a in arms.values() if a.init_from == key][0]}"
                               " fine-tunes it" if any(a.init_from == key
                                                       for a in arms.values()) else "")
                            + " (default: train)")
    p.add_argument("--episodes", type=_int_in(1, rep.MAX_EPISODES), default=tr.DEFAULT_EPISODES,
                   help="held-out test episodes per agent and back end (default: "
                        "%(default)s; JSBSim flies ~1,400 agent steps/s)")
    p.add_argument("--test-seed", type=_int_in(0, rep.MAX_TEST_SEED), default=0,
                   help="seed of the test episodes (default: %(default)s)")
    p.add_argument("--workers", type=_int_in(1, 4096), default=None,
                   help="parallel JSBSim workers for training and evaluation, where the "
                        "installed version has them (default: none)")
    p.add_argument("--baselines", action="store_true",
                   help="also fly the guidance baselines on both back ends (default: off)")
    p.add_argument("--shipped", action="append", default=None, metavar="[LABEL=]PATH",
                   help="also fly this trained agent (e.g. data/agents/sac-jsbsim-level3.zip) "
                        "on both back ends, on --shipped-episodes episodes; repeatable "
                        "(default: none)")
    p.add_argument("--shipped-episodes", type=_int_in(1, rep.MAX_EPISODES),
                   default=tr.DEFAULT_SHIPPED_EPISODES, metavar="N",
                   help="test episodes of each --shipped agent (default: %(default)s)")
    p.add_argument("--paper-scenario", default="explorer", metavar="NAME_OR_TOML",
                   help="scenario of arm a (default: %(default)s)")
    p.add_argument("--paper-aircraft", default="paper-ucav", metavar="NAME_OR_TOML",
                   help="aircraft of arm a (default: %(default)s)")
    p.add_argument("--f16-scenario", default="explorer-f16", metavar="NAME_OR_TOML",
                   help="scenario of arms b, c, d and the baselines (default: %(default)s)")
    p.add_argument("--twin-aircraft", default="f16-twin", metavar="NAME_OR_TOML",
                   help="the F-16's kinematic twin: arm b's aircraft and the kinematic back "
                        "end's (default: %(default)s)")
    p.add_argument("--jsbsim-aircraft", default="f16", metavar="NAME_OR_TOML",
                   help="JSBSim aircraft of arms c, d and the JSBSim back end (default: "
                        "%(default)s)")
    p.add_argument("--config", default=None, metavar="TOML_OR_NAME",
                   help="hyper-parameter file for every arm, as train's (default: the "
                        "project's settings); dynamics, aircraft, scenario, level, target and "
                        "steps are the arm's")
    p.add_argument("--hyperparams", nargs="+", default=None, metavar="NAME=VALUE",
                   help="override settings of every arm, as train's (after --config; "
                        "default: none)")
    p.add_argument("--out-dir", default=None, metavar="DIR",
                   help="new or empty folder of the runs and report.md (default: "
                        "runs/transfer, numbered if taken)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="training progress bars on stderr (default: when stderr is a "
                        "terminal)")
    p.set_defaults(func=_cmd_transfer, argv=None)


def _reproduce_parser(p: argparse.ArgumentParser, ex: Scenario) -> None:
    from fdm_explorer.experiments import reproduce as rep

    default = ", ".join(f"{k}: {v:,}" for k, v in rep.DEFAULT_STEPS.items())
    p.add_argument("--levels", nargs="+", type=int, choices=[int(k) for k in LEVELS],
                   default=[int(k) for k in LEVELS], metavar="LEVEL",
                   help=f"difficulty levels, each once (default: {' '.join(LEVELS)})")
    p.add_argument("--seeds", type=_int_in(1, rep.MAX_SEEDS), default=3, metavar="N",
                   help="training seeds per level: seeds 0 to N-1 (default: %(default)s)")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--steps", type=_int_in(1, 10**9), default=None,
                        help=f"environment steps per run at every level (default: per level, "
                             f"{default})")
    budget.add_argument("--paper-scale", action="store_true",
                        help=f"train {rep.PAPER_EPISODES:,} episodes' worth of steps per level, "
                             "as the paper (hours per run; default: off)")
    p.add_argument("--episodes", type=_int_in(1, rep.MAX_EPISODES), default=1000,
                   help="held-out test episodes per policy and level (default: %(default)s)")
    p.add_argument("--test-seed", type=_int_in(0, rep.MAX_TEST_SEED), default=0,
                   help="seed of the test episodes (default: %(default)s)")
    p.add_argument("--target", choices=TARGET_MODELS, default=None,
                   help=f"target motion (default: the scenario's, {ex.target.model})")
    p.add_argument("--config", default=None, metavar="TOML_OR_NAME",
                   help="hyper-parameter file for every run, as train's (default: the "
                        "project's settings); its level, seed and steps are reproduce's")
    p.add_argument("--hyperparams", nargs="+", default=None, metavar="NAME=VALUE",
                   help="override settings of every run, as train's (after --config; "
                        "default: none)")
    p.add_argument("--jobs", type=_int_in(1, os.cpu_count() or 1), default=1,
                   help="runs trained side by side, one per CPU core at most, each with "
                        "one torch thread; no progress bars (default: %(default)s)")
    p.add_argument("--out-dir", default=None, metavar="DIR",
                   help="new or empty folder of the runs and report.md (default: "
                        "runs/reproduce, numbered if taken)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="training progress bars on stderr (default: when stderr is a "
                        "terminal)")
    p.set_defaults(func=_cmd_reproduce, argv=None)


def _train_parser(p: argparse.ArgumentParser, ex: Scenario) -> None:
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
    p.add_argument("--tau", type=_tau, default=None, metavar="SECONDS",
                   help="operating cycle [s], overrides --level's (setting cycle_s; default: the "
                        "level's)")
    p.add_argument("--boundary", choices=BOUNDARY_RULES, default=None,
                   help="map rule (default: the scenario's)")
    p.add_argument("--aircraft", default=None, metavar="NAME_OR_TOML",
                   help="aircraft profile (default: the back end's)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=None,
                   help=f"seed of the networks, the warm-up and the training episodes "
                        f"(default: {d.seed})")
    p.add_argument("--steps", type=_int_in(1, 10**9), default=None,
                   help=f"environment steps in total (default: {d.steps:,}); with --resume "
                        "a new total")
    p.add_argument("--n-envs", type=_int_in(1, 4096), default=None,
                   help=f"episodes stepped together (default: {d.n_envs})")
    p.add_argument("--workers", type=_int_in(1, 4096), default=None, metavar="N",
                   help="processes stepping the --n-envs episodes, at most n_envs; worth it "
                        "for jsbsim; the episodes depend on (seed, N) (default: "
                        f"{d.workers}, in this process)")
    p.add_argument("--eval-every", type=_int_in(0, 10**9), default=None, metavar="STEPS",
                   help=f"held-out evaluation every STEPS steps, 0: none (default: "
                        f"{d.eval_every:,})")
    p.add_argument("--eval-episodes", type=_int_in(1, 100_000), default=None,
                   help=f"episodes per evaluation (default: {d.eval_episodes})")
    p.add_argument("--checkpoint-every", type=_int_in(0, 10**9), default=None,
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
    p.set_defaults(func=_cmd_train, argv=None)


# --------------------------------------------------------------------------- main


def _say(message: object, prefix: str = "error") -> None:
    """One line on stderr."""
    text = " ".join(str(message).split())
    print(f"fdm-explorer: {prefix}: {text}", file=sys.stderr)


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
        if argv is not None and "argv" in vars(args):
            args.argv = list(argv)
        return int(args.func(args))
    except KeyboardInterrupt:
        if traceback:
            raise
        print("fdm-explorer: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed early (``| head``): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILURE
    except ValueError as exc:  # bad input: options, configuration, output paths
        if traceback:
            raise
        _say(exc)
        return EXIT_USAGE
    except OSError as exc:  # the file system refused while running
        if traceback:
            raise
        _say(exc)
        return EXIT_FAILURE
    except MemoryError as exc:
        if traceback:
            raise
        _say(f"out of memory {exc}: use fewer --episodes")
        return EXIT_FAILURE
    except Exception as exc:
        if traceback:
            raise
        if _is_jsbsim_error(exc):
            _say(f"JSBSim: {exc}")
        elif _is_worker_error(exc):
            _say(exc)
        else:
            _say(f"{type(exc).__name__}: {exc} (a bug: rerun with {TRACEBACK_ENV}=1 for the "
                 "traceback and please report it)", prefix="internal error")
        return EXIT_FAILURE

