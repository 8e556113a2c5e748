"""``fdm-explorer demo``: the shipped SAC agent of the level beside the best guidance
baseline on the same episodes, their metrics and a figure of episode 0 (ground tools
optional: ``--mavlink``, ``--acmi``, ``--offboard``)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from fdm_explorer.cli.common import (
    FIGURE_FORMATS,
    check_output,
    check_work,
    ground_tools,
    resolve_options,
    say_live,
)
from fdm_explorer.cli.options import (
    Once,
    add_command,
    apply_env_id,
    ground_options,
    scenario_options,
    shipped_scenario,
)
from fdm_explorer.config import AircraftProfile, Scenario

#: The best guidance baseline: ``demo`` flies it beside the shipped agent (alone where no
#: agent ships), ``compare-dynamics`` draws it.
DEMO_POLICY = "pursuit-speed"
#: The guidance baseline ``demo`` flies beside the agent, per back end: the fair
#: one of each back end's task (under clip ``pursuit-bound`` is ``pursuit-speed``).
DEMO_BASELINE = {"kinematic": DEMO_POLICY, "jsbsim": "pursuit-bound"}
#: The scenario ``demo`` flies on each back end unless ``--scenario`` says otherwise: the
#: task its shipped agent was trained on (the F-16's: explorer-f16's observation and map).
DEMO_SCENARIO = {"kinematic": "explorer", "jsbsim": "explorer-f16"}


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``demo`` subcommand and its options."""
    p = add_command(
        subparsers,
        "demo",
        "fly the shipped SAC agent of the level beside the "
        "best guidance baseline ("
        + ", ".join(f"{v} on {k}" for k, v in DEMO_BASELINE.items())
        + ") on the same episodes, print their metrics and draw episode 0",
    )
    scenario_options(
        p,
        shipped_scenario(),
        episodes=20,
        scenario_help=(
            "scenario name (in fdm_explorer/scenarios) or path to a scenario TOML file (default: "
            + ", ".join(f"{v} for {k}" for k, v in DEMO_SCENARIO.items())
            + ": the task each back end's shipped agent learned)"
        ),
    )
    p.add_argument(
        "--model",
        action=Once,
        default=None,
        metavar="PATH",
        help="SB3 SAC zip to fly instead (default: data/agents/sac-<dynamics>-"
        "level<L>.zip; the baseline alone when none ships)",
    )
    p.add_argument(
        "--figure",
        default="out/demo_trajectory.png",
        metavar="PATH",
        help="trajectory figure to write, " + "/".join(FIGURE_FORMATS) + " (default: %(default)s)",
    )
    p.add_argument(
        "--offboard",
        action="store_true",
        help="fly the acceleration setpoints of a MAVLink peer "
        "(SET_POSITION_TARGET_LOCAL_NED) instead of a policy (needs --mavlink; "
        "default: off)",
    )
    ground_options(p)
    p.set_defaults(func=run)
    return p


def check_light_inputs(args: argparse.Namespace) -> None:
    """The inputs that need neither torch nor JSBSim to check, checked first so that a bad
    one is refused at once: the model file's path and the signing key file."""
    if args.model is not None:
        from fdm_explorer.policies.model_files import check_model_path

        check_model_path(args.model)
    if getattr(args, "signing_key", None) is not None:
        from fdm_explorer.ground.mavlink.signing import load_signing_key

        load_signing_key(args.signing_key)


def demo_agent(args: argparse.Namespace, level: int) -> Path | None:
    """The agent ``demo`` flies: ``--model``, else the shipped one of this back end and
    level (``--env`` an F-16 id: the F-16 agent, which the twin flies too; None when none
    ships)."""
    from fdm_explorer.envs.ids import FIXED_IDS
    from fdm_explorer.policies.agents import shipped_agent_path

    if args.model is not None:
        return Path(args.model)
    dynamics = "jsbsim" if getattr(args, "env", None) in FIXED_IDS else args.dynamics
    try:
        return shipped_agent_path(dynamics, level)
    except ValueError:
        return None


def run(args: argparse.Namespace) -> int:
    """Check everything (options, figure path, the agent), then fly with the ground tools."""
    apply_env_id(args)
    if args.scenario is None:
        args.scenario = DEMO_SCENARIO[args.dynamics]

    sc, prof = resolve_options(args, args.dynamics)
    check_work(args.episodes, sc, args.dynamics)
    figure = check_output(args.figure, "--figure", figure=True)
    check_light_inputs(args)
    agent_path = None if args.offboard else demo_agent(args, sc.episode.level)
    agent = None
    if agent_path is not None:  # loaded (and checked) before any link opens
        from fdm_explorer.policies.agents import load_policy

        agent = load_policy(agent_path, name="sac")
    with ground_tools(args, sc, prof, args.dynamics) as ground:
        return fly(args, sc, prof, figure, ground, agent_path, agent)


def fly(
    args: argparse.Namespace,
    sc: Scenario,
    prof: AircraftProfile,
    figure: Path,
    ground: Any,
    agent_path: Path | None,
    agent: Any,
) -> int:
    """Fly the agent (or the offboard peer) and the baseline side by side, print their
    metrics and draw episode 0 of each."""
    from fdm_explorer.evaluation.side_by_side import fly_side_by_side
    from fdm_explorer.policies.baselines import make_baseline
    from fdm_explorer.reports.tables import flown_in_words, metrics_table

    flown: list[tuple[str, Any]] = []
    if args.offboard:
        flown.append(("offboard", ground.policy()))
    elif agent_path is not None:
        flown.append((agent_path.stem, agent))
    baseline = DEMO_BASELINE[args.dynamics]
    if not args.offboard:
        flown.append((baseline, make_baseline(baseline, sc, prof, seed=args.seed)))
    ground.set_what(f"{flown[0][0]} on {args.dynamics}")
    t0 = time.perf_counter()
    say_live(args.episodes, sc, ground)
    results = fly_side_by_side(
        flown, sc, prof, args.dynamics, args.episodes, args.seed, stream=ground.stream
    )
    summaries = [s for s, _ in results]
    what = (
        f"trained agent {agent_path} beside the best guidance baseline, {baseline}"
        if agent_path is not None
        else "the acceleration setpoints of a MAVLink peer (offboard)"
        if args.offboard
        else f"policy {baseline} (no trained agent ships for the {args.dynamics} back end "
        f"at level {sc.episode.level})"
    )
    if ground.stream is not None:
        what += f"; {flown[0][0]} streamed"
    print(
        f"fdm-explorer demo: {what}; {flown_in_words(summaries[0])}; {args.episodes} "
        f"episodes each in {time.perf_counter() - t0:.1f} s"
    )
    print(metrics_table(summaries))
    for s in summaries:
        print(f"terminations ({s['policy']}):", s["terminations"])
    from fdm_explorer.reports.plots import plot_trajectories

    firsts = [(f"UCAV ({name})", traj) for (name, _), (_, traj) in zip(flown, results, strict=True)]
    caught = ", ".join(
        f"{name}: {traj.metrics['captured']}"
        for (name, _), (_, traj) in zip(flown, results, strict=True)
    )
    path = plot_trajectories(
        firsts,
        sc.map,
        figure,
        title=f"{sc.name}, level {sc.episode.level}, episode 0 (captured - {caught})",
        capture_distance_m=sc.episode.capture_distance_m,
    )
    print(f"trajectory figure: {path}")
    for line in ground.summary():
        print(line)
    return 0
