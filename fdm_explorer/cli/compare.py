"""``fdm-explorer compare-dynamics``: the same policies and initial states through the
kinematic model and JSBSim's F-16, side by side, with a figure of one episode through both
back ends."""

from __future__ import annotations

import argparse
import json
import shlex
import time
from typing import Any

from fdm_explorer.cli.common import (
    FIGURE_FORMATS,
    MAX_COMPARE_STEPS,
    MAX_POLICY_STEPS,
    check_distinct,
    check_output,
    check_work,
)
from fdm_explorer.cli.demo import DEMO_POLICY
from fdm_explorer.cli.options import (
    add_command,
    scenario_options,
    shipped_scenario,
    workers_option,
)
from fdm_explorer.config import Scenario


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``compare-dynamics`` subcommand and its options."""
    from fdm_explorer.policies.baselines import BASELINES, COMPARE_POLICIES

    p = add_command(
        subparsers,
        "compare-dynamics",
        "the same policies and initial states "
        "through the kinematic model and JSBSim's F-16, side by side",
    )
    p.add_argument(
        "--policies",
        nargs="+",
        choices=BASELINES,
        default=list(COMPARE_POLICIES),
        metavar="POLICY",
        help=f"policies to fly, each once: {', '.join(BASELINES)} "
        f"(default: {' '.join(COMPARE_POLICIES)})",
    )
    scenario_options(
        p,
        shipped_scenario(),
        episodes=200,
        dynamics=False,
        boundary_default="terminate",
        aircraft_default="f16",
    )
    workers_option(
        p, what="processes flying the JSBSim episodes (the kinematic ones fly in this process)"
    )
    p.add_argument(
        "--figure",
        default="out/compare_dynamics.png",
        metavar="PATH",
        help="figure of one episode through both back ends, "
        + "/".join(FIGURE_FORMATS)
        + " (default: %(default)s)",
    )
    p.add_argument(
        "--figure-policy",
        default=None,
        choices=BASELINES,
        metavar="POLICY",
        help=f"whose episode 0 the figure shows, one of --policies (default: "
        f"{DEMO_POLICY} if flown, else the last of --policies)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the results as one JSON object instead of the tables (default: off)",
    )
    p.add_argument(
        "--json-out",
        default=None,
        metavar="PATH",
        help="also write the results to this JSON file (default: none)",
    )
    p.set_defaults(func=run)
    return p


def compare_command(args: argparse.Namespace, sc: Scenario) -> str:
    """The command line that reproduces this comparison (every value spelt out)."""
    parts = [
        "fdm-explorer",
        "compare-dynamics",
        "--policies",
        *args.policies,
        "--scenario",
        args.scenario,
        "--level",
        str(sc.episode.level),
        "--target",
        sc.target.model,
        "--boundary",
        sc.map.boundary,
        "--aircraft",
        args.aircraft,
        "--episodes",
        str(args.episodes),
        "--seed",
        str(args.seed),
    ]
    if args.tau is not None:
        parts += ["--tau", f"{args.tau:g}"]
    return shlex.join(parts)


def figure_policy(args: argparse.Namespace) -> str:
    """``--figure-policy``, checked, else :data:`DEMO_POLICY` if flown, else the last."""
    if len(set(args.policies)) != len(args.policies):
        raise ValueError(f"--policies {' '.join(args.policies)}: each policy once")
    if args.figure_policy is None:
        return DEMO_POLICY if DEMO_POLICY in args.policies else args.policies[-1]
    if args.figure_policy not in args.policies:
        raise ValueError(
            f"--figure-policy {args.figure_policy} is not among --policies "
            f"({' '.join(args.policies)})"
        )
    return args.figure_policy


def run(args: argparse.Namespace) -> int:
    """Check the options and outputs, fly both back ends, draw, print (or write) results."""
    from fdm_explorer.evaluation.compare import BACKENDS, compare_dynamics, comparison_table, setups

    drawn = figure_policy(args)
    runs = setups(
        scenario=args.scenario,
        level=args.level,
        target=args.target,
        tau=args.tau,
        aircraft=args.aircraft,
        boundary=args.boundary,
    )
    sc = runs["kinematic"][0]
    check_work(
        args.episodes,
        sc,
        "jsbsim",
        what="compare-dynamics (every trajectory kept)",
        limit=min(MAX_COMPARE_STEPS, MAX_POLICY_STEPS["jsbsim"]),
    )
    figure = check_output(args.figure, "--figure", figure=True)
    json_out = None if args.json_out is None else check_output(args.json_out, "--json-out")
    check_distinct([("--figure", args.figure), ("--json-out", args.json_out)])
    command = compare_command(args, sc)
    t0 = time.perf_counter()
    res = compare_dynamics(
        args.policies,
        scenario=args.scenario,
        level=args.level,
        target=args.target,
        tau=args.tau,
        episodes=args.episodes,
        seed=args.seed,
        aircraft=args.aircraft,
        boundary=args.boundary,
        workers=args.workers,
    )
    wall = time.perf_counter() - t0
    from fdm_explorer.reports.plots import plot_trajectories

    ex = res["policies"][drawn]["example"]
    fig = plot_trajectories(
        [(f"{dyn} ({drawn})", ex[dyn]) for dyn in BACKENDS],
        sc.map,
        figure,
        title=f"same policy, same start: kinematic vs JSBSim F-16 "
        f"({sc.name}, level {sc.episode.level}, episode 0)",
        capture_distance_m=sc.episode.capture_distance_m,
    )
    for per in res["policies"].values():
        per.pop("example")
    res["command"] = command
    res["wall_s"] = round(wall, 1)
    if json_out is not None:
        from fdm_explorer.files import write_json

        json_out.parent.mkdir(parents=True, exist_ok=True)
        write_json(json_out, res)  # atomically, as every result file
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"{command}  ({wall:.0f} s)")
    print(comparison_table(res))
    print(f"trajectory figure: {fig}")
    if json_out is not None:
        print(f"results: {json_out}")
    return 0
